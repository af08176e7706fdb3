"""Exception types of the package.

Scripts turn an :class:`InputError` into a one-line message on stderr and exit code 2.
"""


class MjquadError(Exception):
    """Base class of every error mjquad raises on purpose."""


class InputError(MjquadError, ValueError):
    """Bad input from the user: a value, a file or an option. The message names it and what was expected."""


class ModelError(InputError):
    """An MJCF file that is missing, unreadable, invalid or lacks an element mjquad needs."""
