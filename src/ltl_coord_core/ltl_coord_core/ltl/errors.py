"""Errors of the LTL front end."""

from __future__ import annotations

_WINDOW = 36
"""Characters shown either side of the caret when the formula line is long."""


class LtlSyntaxError(ValueError):
    """A formula that does not parse (or exceeds a limit).

    `position` is the 0-based character offset of the offending place in `text`; `str(err)` names the
    1-based column and shows the formula with a caret under that column.
    """

    def __init__(self, message: str, position: int, text: str):
        self.message = message
        self.position = max(0, min(position, len(text)))
        self.text = text
        super().__init__(self._render())

    @property
    def line(self) -> int:
        """1-based line of the position (formulas are usually one line)."""
        return self.text.count("\n", 0, self.position) + 1

    @property
    def column(self) -> int:
        """1-based column of the position within its line."""
        line_start = self.text.rfind("\n", 0, self.position) + 1
        return self.position - line_start + 1

    def _render(self) -> str:
        line_start = self.text.rfind("\n", 0, self.position) + 1
        line_end = self.text.find("\n", self.position)
        if line_end < 0:
            line_end = len(self.text)
        shown = self.text[line_start:line_end].replace("\t", " ")
        offset = self.column - 1
        if len(shown) > 2 * _WINDOW:
            lo = max(0, offset - _WINDOW)
            hi = min(len(shown), offset + _WINDOW)
            prefix = "..." if lo > 0 else ""
            suffix = "..." if hi < len(shown) else ""
            shown = prefix + shown[lo:hi] + suffix
            offset = offset - lo + len(prefix)
        where = f"column {self.column}"
        if "\n" in self.text:
            where = f"line {self.line}, {where}"
        caret = " " * offset + "^"
        return f"{self.message} at {where}\n  {shown}\n  {caret}"

    def __reduce__(self) -> tuple[type[LtlSyntaxError], tuple[str, int, str]]:
        return (type(self), (self.message, self.position, self.text))
