"""The error the CLI turns into one clean line and a non-zero exit instead of a traceback.

The bottom of the package: every layer may import it, it imports only the core."""

from __future__ import annotations

from ltl_coord_core.exit_codes import ExitCode


class CliError(Exception):
    """A user-facing failure: printed as `ltl-coord CMD: error: <message>`, exit status `code`."""

    def __init__(self, message: str, code: int = ExitCode.USAGE):
        super().__init__(message)
        self.code = code


def one_line(exc: BaseException) -> str:
    """The message of `exc` on one line (a formula error's caret drawing is left out)."""
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
