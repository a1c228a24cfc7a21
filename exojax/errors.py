"""One error type for bad user input: the message names the file and the problem."""


class InputError(ValueError):
    """Bad input file or parameter. ``str(err)`` is one line: ``<source>: <problem>``."""

    def __init__(self, source, problem):
        self.source = str(source)
        self.problem = str(problem).replace("\n", " ")
        super().__init__(f"{self.source}: {self.problem}")
