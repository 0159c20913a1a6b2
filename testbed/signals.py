"""Signal handlers for the length of a block: :func:`handling`.

A leaf (standard library only), shared by the commands that turn SIGINT, SIGTERM or SIGHUP into
a stop of their own (``testbed run``, ``testbed batch``, ``testbed falsify``, ``testbed
vehicles``, ``testbed companion``); each brings its own handler.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import Any

#: A signal handler as :func:`signal.signal` takes it: called with the signal number and the
#: interrupted frame.
Handler = Callable[[int, FrameType | None], Any]


@contextlib.contextmanager
def handling(signals: Iterable[int], handler: Handler) -> Iterator[None]:
    """While inside, each of ``signals`` calls ``handler``; on exit (normal, or by an exception,
    the handler's own included) the handlers that were there before are put back, so nested
    blocks unwind to the enclosing block's handler. Python runs signal handlers in the main
    thread only, and sets them only there: in another thread nothing changes.

    A handler may itself install another for a signal (to ignore a repeat while it cleans up,
    say); that one lasts until the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, Any] = {}
    try:
        for signum in signals:
            previous.setdefault(signum, signal.signal(signum, handler))
        yield
    finally:
        for signum, earlier in previous.items():
            signal.signal(signum, earlier)
