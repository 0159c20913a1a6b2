"""The one error type for bad input: it names the file (or option), the field and the line."""

from __future__ import annotations


class ScenarioError(Exception):
    """Bad input. The CLI prints ``str(err)`` on one line and exits with code 2.

    Attributes:
        source: the file path, or the option (``--set``) the bad value came from.
        field: dotted path of the offending field (``formation.edges[1]``), or None for the file.
        message: what is wrong and what was expected.
        line: 1-based line in ``source`` when known.
    """

    def __init__(
        self, source: str, field: str | None, message: str, line: int | None = None
    ) -> None:
        super().__init__(message)
        self.source = source
        self.field = field
        self.message = message
        self.line = line

    def __str__(self) -> str:
        where = self.source if self.line is None else f"{self.source}:{self.line}"
        text = (
            f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        )
        return one_line(text)


def one_line(text: str) -> str:
    """Fold line breaks and runs of white space so an error is always a single line."""
    return " ".join(text.split())
