"""Exceptions of the KIMA package.

Every error raised on bad user input is a subclass of :class:`KimaError`;
errors on bad values are also :class:`ValueError` so that generic callers can
catch them.
"""

__all__ = ["KimaError", "KimaValueError", "KimaFileError", "KimaModeError", "KimaBuildError"]


class KimaError(Exception):
    """Base class of all errors raised by the ``solver`` package."""


class KimaValueError(KimaError, ValueError):
    """An argument or parameter has an invalid value.

    Parameters
    ----------
    field : str
        Name of the offending argument, parameter or column.
    message : str
        What is wrong with it.
    """

    def __init__(self, field, message):
        self.field = field
        super().__init__(f"{field}: {message}")


class KimaFileError(KimaError, ValueError):
    """A property, table or data file is missing or malformed.

    The message names the file and, where known, the row and column.
    """


class KimaModeError(KimaError):
    """A model mode is requested that is not available (e.g. MF without a table)."""


class KimaBuildError(KimaError):
    """Building an artefact failed (e.g. compiling the FMU's native binary); the message says why."""
