"""Resident memory of this process, for the lifecycle and soak scripts."""

from __future__ import annotations


def rss_mb() -> float:
    """Resident set size of this process (MB = 2**20 bytes), from /proc/self/status."""
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")
