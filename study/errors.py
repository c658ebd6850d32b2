"""Errors a user can cause. The CLI prints them as one sentence and exits with code 2."""


class UserError(Exception):
    """Bad input (file, field, and the fix named in the message)."""


class Stopped(KeyboardInterrupt):
    """The user stopped a command (Ctrl-C or SIGTERM). The CLI prints the message and exits with
    128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum
        self.exit_code = 128 + signum

    def __reduce__(self) -> tuple:
        return (Stopped, (str(self), self.signum))
