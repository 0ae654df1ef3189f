"""The one exception type that reaches users as a one-line message."""


class RlhpError(Exception):
    """A problem with the user's input or run directory, reported as one line (CLI exit code 2)."""


class Terminated(KeyboardInterrupt):
    """The run was sent SIGTERM (Slurm, Kubernetes, systemd, ``docker stop``): like Ctrl-C, it
    checkpoints, stops its workers and exits (code 143, 128 + SIGTERM)."""
