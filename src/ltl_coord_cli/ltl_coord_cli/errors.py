"""The one exception type the CLI turns into a clean message and a non-zero exit."""

from ltl_coord_core.exit_codes import ExitCode


class CliError(Exception):
    """A user-facing failure: printed as `ltl-coord: error: <message>`, exit status `code`."""

    def __init__(self, message: str, code: int = ExitCode.USAGE):
        super().__init__(message)
        self.code = code
