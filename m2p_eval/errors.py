"""The one exception type for bad input that a user can fix.

Every reader raises :class:`InputError` with one sentence that names the file (and the row or
field where there is one) and says what was expected. The command line prints that sentence and
exits with status 2, without a traceback. It is the only module every stage may import.
"""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """Bad input from the user: the message is one complete sentence meant for them."""

    def __init__(self, message: str, path: str | PathLike[str] | None = None) -> None:
        self.path = None if path is None else str(path)
        if path is not None and str(path) not in message:
            message = f"{path}: {message}"
        super().__init__(message)
