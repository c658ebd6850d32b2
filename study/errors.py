"""Errors a user can cause. The CLI prints them as one sentence and exits with code 2."""


class UserError(Exception):
    """Bad input (file, field, and the fix named in the message)."""
