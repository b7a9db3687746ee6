"""Errors and exit statuses of ./atlas replay."""

EXIT_SAME, EXIT_DIVERGED, EXIT_USAGE, EXIT_NODE_FAILED = 0, 1, 2, 3


class ReplayError(Exception):
    """A usage or bag error (exit 2)."""


class NodeFailed(Exception):
    """The replayed node could not run a step (exit 3)."""
