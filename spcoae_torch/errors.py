"""Errors a user can cause and fix: the CLI prints them without a traceback."""


class UserError(Exception):
    """Bad input from the user (a file, an option, a value); the message says what was wrong."""
