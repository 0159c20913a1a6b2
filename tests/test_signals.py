"""testbed.signals.handling: the handler runs inside the block, the handlers that were there
before are back after it (normal exit, an exception, the handler's own exception), nested blocks
unwind one level at a time, and outside the main thread nothing changes.

SIGUSR1 and SIGUSR2 stand for the commands' signals, so the test runner's own SIGINT / SIGTERM
handling is never touched; every test puts back what it found."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import pytest

from testbed.signals import handling

A, B = signal.SIGUSR1, signal.SIGUSR2


class _BoomError(Exception):
    pass


@pytest.fixture(autouse=True)
def _own_handlers():
    """Known Python handlers on A and B before each test, and the original ones after."""
    seen: list[tuple[str, int]] = []

    def outer(signum: int, _frame: object) -> None:
        seen.append(("outer", signum))

    saved = {s: signal.signal(s, outer) for s in (A, B)}
    yield outer, seen
    for s, h in saved.items():
        signal.signal(s, h)


def _recorder(log: list[tuple[str, int]], name: str):
    def handler(signum: int, _frame: object) -> None:
        log.append((name, signum))

    return handler


def test_the_handler_runs_inside_and_the_previous_one_is_back_after(_own_handlers):
    outer, seen = _own_handlers
    with handling((A, B), _recorder(seen, "inner")):
        assert signal.getsignal(A) is not outer
        signal.raise_signal(A)
        signal.raise_signal(B)
    assert signal.getsignal(A) is outer and signal.getsignal(B) is outer
    signal.raise_signal(A)
    assert seen == [("inner", A), ("inner", B), ("outer", A)]


def test_restored_when_the_block_raises(_own_handlers):
    outer, seen = _own_handlers
    with pytest.raises(_BoomError), handling((A, B), _recorder(seen, "inner")):
        raise _BoomError
    assert signal.getsignal(A) is outer and signal.getsignal(B) is outer


def test_restored_when_the_handler_raises_and_after_it_replaced_itself(_own_handlers):
    """The pattern of ``testbed run``: the handler ignores a repeat, then raises to unwind."""
    outer, _ = _own_handlers

    def stop(signum: int, _frame: object) -> None:
        for s in (A, B):
            signal.signal(s, signal.SIG_IGN)
        raise _BoomError(signum)

    with pytest.raises(_BoomError) as caught, handling((A, B), stop):
        signal.raise_signal(B)
    assert caught.value.args == (B,)
    assert signal.getsignal(A) is outer and signal.getsignal(B) is outer


def test_nested_blocks_unwind_to_the_enclosing_handler(_own_handlers):
    outer, seen = _own_handlers
    first, second = _recorder(seen, "first"), _recorder(seen, "second")
    with handling((A,), first):
        with handling((A, B), second):
            signal.raise_signal(A)
        assert signal.getsignal(A) is first  # not the default, not the outermost
        assert signal.getsignal(B) is outer
        signal.raise_signal(A)
    assert signal.getsignal(A) is outer
    assert seen == [("second", A), ("first", A)]


def test_a_signal_named_twice_gets_its_own_previous_handler_back(_own_handlers):
    outer, seen = _own_handlers
    with handling((A, A, B), _recorder(seen, "inner")):
        pass
    assert signal.getsignal(A) is outer


def test_outside_the_main_thread_nothing_changes(_own_handlers):
    outer, seen = _own_handlers
    errors: list[BaseException] = []
    inside: list[object] = []

    def body() -> None:
        try:
            with handling((A, B), _recorder(seen, "inner")):
                inside.append(signal.getsignal(A))
        except BaseException as exc:  # signal.signal raises ValueError off the main thread
            errors.append(exc)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert errors == [] and inside == [outer]
    assert signal.getsignal(A) is outer


def test_a_signal_that_cannot_be_handled_leaves_the_others_as_they_were(_own_handlers):
    outer, seen = _own_handlers
    with pytest.raises((ValueError, OSError)), handling((A, signal.SIGKILL), _recorder(seen, "x")):
        pass  # SIGKILL cannot be caught: signal.signal refuses it after A was set
    assert signal.getsignal(A) is outer


def test_it_is_a_leaf():
    """Importing it loads nothing else of the testbed (the command line imports it lazily)."""
    code = "import sys, testbed.signals; print(*(m for m in sys.modules if m[:7] == 'testbed'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert sorted(out.stdout.split()) == ["testbed", "testbed.signals"]
