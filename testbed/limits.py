"""The limits on input: what the testbed refuses up front because it could not finish it in
bounded time or memory (docs/scenarios.md, "Limits", lists each with its reason).

Every reader of a user's file goes through :func:`read_regular_file` (a regular file, at most so
many bytes, read once); YAML goes through :func:`check_yaml_tree` before it is turned into data
(aliases are counted each time they are used, so a few hundred bytes cannot expand into
gigabytes). This module is a leaf: it imports nothing else of the package.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import yaml

MIB = 1024 * 1024

MAX_SCENARIO_BYTES = 1 * MIB
"""A scenario file (and a sweep or baseline file) is at most 1 MiB: a 1000-agent scenario is
about 120 kB."""

MAX_YAML_NODES = 100_000
"""Scalars, sequences and mappings of one YAML document, every alias counted as a copy of what
it names (a 1000-agent scenario on a ring is about 20 000; each node costs some 10 us to parse,
check, build and validate)."""

MAX_YAML_DEPTH = 100
"""Nesting levels of one YAML document (a scenario needs about 8)."""

MAX_AGENTS = 1000
"""Followers of any scenario (the build and the leader's speed envelope grow with n)."""

MAX_MAVLINK_AGENTS = 254
"""Followers of a scenario with JSBSim aircraft or with any sensor or network model: follower i
is MAVLink system id i + 1 and the leader n + 1, and system ids are 1..255 (uint8, 0 is the
broadcast address); see testbed.environment.network.codec.MAX_SYSTEM_ID."""

MAX_RECORD_BYTES = 4 * 10**9
"""Memory the recorder and the run's time-series table may need, estimated by
:func:`record_bytes` (4 GB)."""

MAX_AIRCRAFT_BYTES = 16 * MIB
"""All files of one aircraft folder together (the shipped X8 folder is about 40 kB)."""

MAX_AIRCRAFT_FILES = 1000
"""Files and folders in one aircraft folder."""

MAX_TABLE_ROWS = 10_000
"""Rows of one ``<tableData>`` of an aircraft's XML: JSBSim's table parser takes time quadratic
in the rows (10 000 rows: 0.06 s; 100 000: 5 s; 2 000 000: more than 15 min, deaf to Ctrl-C)."""

MAX_BENCH_DURATION_S = 3600.0
"""``testbed bench --duration``: simulated seconds per measurement."""


class InputLimitError(ValueError):
    """Input refused by a limit of this module; ``str`` says which and what was found."""


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, for a message: ``a FIFO (named pipe)``, ``a directory``, ..."""
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def size_text(n_bytes: float) -> str:
    """A byte count for a message: ``1 MiB``, ``3.2 GB``, ``712 bytes``."""
    if n_bytes >= 10**9:
        return f"{n_bytes / 1e9:.3g} GB"
    if n_bytes >= MIB and n_bytes % MIB == 0:
        return f"{n_bytes // MIB:.0f} MiB"
    if n_bytes >= 10**6:
        return f"{n_bytes / 1e6:.3g} MB"
    return f"{n_bytes:.0f} bytes"


def read_regular_file(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``max_bytes``.

    Refuses directories, FIFOs and devices without reading them (``/dev/zero`` would never end,
    a FIFO would block), checks the size before reading and reads at most ``max_bytes + 1``
    bytes (a file growing meanwhile). Raises FileNotFoundError for a missing path,
    InputLimitError for the rest (the message starts lower case, e.g. ``not a regular file (a
    FIFO (named pipe))``), OSError when reading fails.
    """
    info = os.stat(path)  # follows a link: what is read is what it points at
    if not stat.S_ISREG(info.st_mode):
        raise InputLimitError(f"not a regular file ({file_kind(info.st_mode)})")
    if info.st_size > max_bytes:
        raise InputLimitError(
            f"is {size_text(info.st_size)}, more than the {size_text(max_bytes)} allowed"
        )
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a swapped-in FIFO: no wait
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputLimitError(f"not a regular file ({file_kind(info.st_mode)})")
        chunks: list[bytes] = []
        left = max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, MIB))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise InputLimitError(f"is more than the {size_text(max_bytes)} allowed")
    return data


def check_yaml_tree(
    root: yaml.Node, max_nodes: int = MAX_YAML_NODES, max_depth: int = MAX_YAML_DEPTH
) -> int:
    """The number of nodes ``root`` stands for with every alias expanded, counted in document
    order in time linear in the composed tree (which shares one node among all its aliases) and
    never beyond ``max_nodes`` + 1 of them.

    Raises :class:`YamlLimitError` when the count exceeds ``max_nodes``, the nesting
    ``max_depth``, or an alias refers to a node that contains it (a recursive structure), with
    the line of the node where that was found and the key path of the first place it appears:
    for an alias bomb, where its anchor is defined.
    """
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()
    count = 0
    stack: list[tuple[yaml.Node, int, bool]] = [(root, 0, False)]
    while stack:
        node, depth, done = stack.pop()
        key = id(node)
        if done:
            open_nodes.discard(key)
            sizes[key] = 1 + sum(sizes[id(child)] for child in _children(node))
            continue
        if key in sizes:  # an alias of a node counted before: counts again, whole
            count += sizes[key]
        else:
            if key in open_nodes:
                message = "an alias refers to a node that contains it (recursive)"
                raise YamlLimitError(message, node, _path_to(root, node, key_of_alias=True))
            if depth >= max_depth:
                message = f"YAML nesting is deeper than {max_depth} levels"
                raise YamlLimitError(message, node, _path_to(root, node)[:4])
            count += 1
            open_nodes.add(key)
            stack.append((node, depth, True))
            stack.extend((child, depth + 1, False) for child in reversed(_children(node)))
        if count > max_nodes:
            message = (f"YAML expands to more than {max_nodes} nodes (an alias counts as a copy "
                       "of what it names each time it is used)")  # fmt: skip
            raise YamlLimitError(message, node, _path_to(root, node))
    return count


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    if isinstance(node, yaml.SequenceNode):
        return node.value
    return []


def _path_to(
    root: yaml.Node, target: yaml.Node, key_of_alias: bool = False
) -> tuple[str | int, ...]:
    """The key path (``("duration_s", 5)``) of the first place, in document order, where
    ``target`` appears under ``root``; with ``key_of_alias``, of the first place where it appears
    inside itself (a recursive alias). Only called for an error: each node is visited once."""
    seen: set[int] = set()
    stack: list[tuple[yaml.Node, tuple[str | int, ...], bool]] = [(root, (), False)]
    while stack:
        node, loc, inside = stack.pop()
        if node is target and (inside or not key_of_alias):
            return loc
        inside = inside or node is target
        if id(node) in seen and not (node is target and key_of_alias):
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            children = []
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else "?"
                children += [(k, loc), (v, (*loc, name))]
        elif isinstance(node, yaml.SequenceNode):
            children = [(child, (*loc, i)) for i, child in enumerate(node.value)]
        else:
            children = []
        stack.extend((child, where, inside) for child, where in reversed(children))
    return ()


class YamlLimitError(InputLimitError):
    """A YAML document beyond a limit of :func:`check_yaml_tree`: ``line`` (1-based) and ``loc``
    (the key path, ``("duration_s", 5)``) of the node where it was found."""

    def __init__(self, message: str, node: yaml.Node, loc: tuple[str | int, ...] = ()) -> None:
        super().__init__(message)
        self.line = node.start_mark.line + 1 if node.start_mark is not None else None
        self.loc = loc


def record_bytes(
    samples: int, agents: int, dimension: int, directed_edges: int, extra_columns: int
) -> int:
    """Estimated peak memory (bytes) of a run's recording: the recorder's arrays (per sample and
    agent: error norm, speed, desired speed, speed command, pointing error, the vectors q,
    q_des, zeta, zeta_g of ``dimension`` entries, ``extra_columns`` block columns; per sample the
    leader's position and rotation, one age per directed edge) plus the time-series table built
    from them at the end (one row per agent and sample: the same columns and the leader's
    position), 8 bytes a value."""
    m = dimension
    per_agent = 5 + 4 * m + extra_columns
    recorder = agents * per_agent + m * m + 2 * m + 5 + directed_edges
    table = agents * (per_agent + m + 2)
    return 8 * samples * (recorder + table)
