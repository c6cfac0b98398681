"""The one exception type the CLI turns into a one-line error message."""


class TaskexpError(Exception):
    """A user-facing error: bad input, an unusable database, an unknown name.

    The CLI prints ``error: <message>`` and exits non-zero; library users catch it.
    """
