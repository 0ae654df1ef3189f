"""The one exception type that reaches users as a one-line message."""


class RlhpError(Exception):
    """A problem with the user's input or run directory, reported as one line (CLI exit code 2)."""
