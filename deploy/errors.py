"""Errors the command line reports to its user without a traceback.

Its own module, not `deploy.cli`: run as `python -m deploy.cli` that module is
`__main__`, and a class defined there would not be the one the commands raise."""


class UsageError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""
