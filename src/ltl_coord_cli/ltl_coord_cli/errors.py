"""The errors the CLI turns into one clean line and a non-zero exit instead of a traceback."""

from __future__ import annotations

from ltl_coord_core.exit_codes import ExitCode


class CliError(Exception):
    """A user-facing failure: printed as `ltl-coord CMD: error: <message>`, exit status `code`."""

    def __init__(self, message: str, code: int = ExitCode.USAGE):
        super().__init__(message)
        self.code = code


def user_error_types() -> tuple[type[BaseException], ...]:
    """Every exception type that only bad input (a file, a key, an argument) can cause.

    The CLI prints these as one line with exit status 2; anything else is a bug and keeps its
    traceback."""
    from ltl_coord_cli.domain_lease import LeaseError
    from ltl_coord_core.auth.keyfile import KeyFileError
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.ltl.translate import TranslationLimitError
    from ltl_coord_core.runformat import RunFormatError
    from ltl_coord_core.scenario import ScenarioError

    return (
        KeyFileError,
        ScenarioError,
        RunFormatError,
        LtlSyntaxError,
        TranslationLimitError,
        NoPlanError,
        PlanInputError,
        LeaseError,
    )


def one_line(exc: BaseException) -> str:
    """The message of `exc` on one line (a formula error's caret drawing is left out)."""
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
