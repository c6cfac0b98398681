"""The exception types the CLI turns into one-line error messages (exit status 2)."""


class TaskexpError(Exception):
    """A user-facing error: bad input, an unusable database, an unknown name.

    The CLI prints ``error: <message>`` and exits with status 2; library users catch it.
    """


class ConfigError(TaskexpError):
    """An invalid value of a configuration field, named neutrally (``std``, ``bias_init``).

    The library message reads ``<field> <problem>``; the CLI shows the field as its flag
    (``--std``, ``--bias-init``) through :meth:`for_flag`.

    :param field: the configuration field.
    :param problem: what is wrong, e.g. ``must be positive, got -1``.
    """

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field} {problem}")
        self.field = field
        self.problem = problem

    def for_flag(self) -> str:
        """The message with the field written as a command-line flag."""
        return f"--{self.field.replace('_', '-')} {self.problem}"
