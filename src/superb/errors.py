"""Errors that the command line turns into a one-line message and exit code 2."""


class SuperbError(Exception):
    """Any error caused by the user's input or configuration, not by a bug."""


class DataError(SuperbError, ValueError):
    """A dataset or file is malformed.

    The message always names where the problem is (file, field) and what it is, on one line.
    """

    def __init__(self, field: str, problem: str, source: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}field '{field}': {problem}")

    def with_source(self, source: str) -> "DataError":
        """The same error, now naming the file it came from."""
        return DataError(self.field, self.problem, source)
