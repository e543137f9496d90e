"""Errors that reach the user as one line and a non-zero exit (never a traceback)."""


class UserError(Exception):
    """Bad input from the user (a file, a flag, a terminal). The CLI prints `error: <msg>`
    on one line and exits with `exit_code`."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code


class WorldSpecError(UserError):
    """A world file is malformed, has an unknown version or class, or points outside its folder."""
