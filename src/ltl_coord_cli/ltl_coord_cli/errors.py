"""The one exception type the CLI turns into a clean message and a non-zero exit."""


class CliError(Exception):
    """A user-facing failure: printed as `ltl-coord: error: <message>`, exit status `code`."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code
