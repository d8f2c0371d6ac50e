"""Errors the command line reports to its user without a traceback.

Its own module, not `deploy.cli`: run as `python -m deploy.cli` that module is
`__main__`, and a class defined there would not be the one the commands raise."""


from messages.names import name_problem


class UsageError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


def require_names(flags: dict[str, object]) -> None:
    """A UsageError for the first option whose value cannot be a name (a key chunk), e.g.
    ``require_names({"--robot": args.robot, "--session": args.session})``."""
    for flag, value in flags.items():
        problem = name_problem(value)
        if problem is not None:
            raise UsageError(f"{flag}: {problem}")
