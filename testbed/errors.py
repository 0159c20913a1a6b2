"""The one error type for bad input: it names the file (or option), the field and the line."""

from __future__ import annotations

import reprlib


class ScenarioError(Exception):
    """Bad input. The CLI prints ``str(err)`` on one line and exits with code 2.

    Attributes:
        source: the file path, or the option (``--set``) the bad value came from.
        field: dotted path of the offending field (``formation.edges[1]``), or None for the file.
        message: what is wrong and what was expected.
        line: 1-based line in ``source`` when known.
        problems: every problem found when there are several (``testbed validate`` prints each
            on its own line); empty when this error is the only one. ``str(err)`` is the first
            with "(and N more problems)".
    """

    def __init__(
        self, source: str, field: str | None, message: str, line: int | None = None
    ) -> None:
        super().__init__(message)
        self.source = source
        self.field = field
        self.message = message
        self.line = line
        self.problems: tuple[ScenarioError, ...] = ()

    def __str__(self) -> str:
        where = self.source if self.line is None else f"{self.source}:{self.line}"
        field, message = (
            clip(self.field or "", MAX_FIELD_CHARS),
            clip(self.message, MAX_MESSAGE_CHARS),
        )
        text = f"{where}: {field}: {message}" if field else f"{where}: {message}"
        more = len(self.problems) - 1
        if more > 0:
            plural = "s" if more > 1 else ""
            text += f" (and {more} more problem{plural}: testbed validate lists them)"
        return one_line(text)


def one_line(text: str) -> str:
    """Fold line breaks and runs of white space so an error is always a single line."""
    return " ".join(text.split())


MAX_SHOWN_CHARS = 80
"""A value quoted in an error message (:func:`show`) is at most this long."""
MAX_FIELD_CHARS = 200
MAX_MESSAGE_CHARS = 1000
"""The field and the message of a :class:`ScenarioError` line are clipped to these lengths."""


class _BoundedRepr(reprlib.Repr):
    def repr_int(self, x: int, level: int) -> str:
        try:
            return super().repr_int(x, level)
        except ValueError:  # more digits than int -> str converts
            return f"<an integer of {x.bit_length()} bits>"


_REPR = _BoundedRepr()
_REPR.maxlevel = 3
_REPR.maxdict = _REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = 6
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = MAX_SHOWN_CHARS


def show(value: object, limit: int = MAX_SHOWN_CHARS) -> str:
    """``repr(value)`` for an error message, bounded in time and length whatever the value: a
    few entries of each container, three levels deep, at most ``limit`` characters (an alias
    bomb or a megabyte string costs no more than a short list)."""
    return clip(_REPR.repr(value), limit)


def clip(text: str, limit: int) -> str:
    """``text`` cut to ``limit`` characters, ending in ``...`` when cut."""
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."
