"""Exceptions of the KIMA package.

Every error raised on bad user input is a subclass of :class:`KimaError`;
errors on bad values are also :class:`ValueError` so that generic callers can
catch them.
"""

__all__ = ["KimaError", "KimaValueError", "KimaFileError", "KimaModeError", "KimaClampedError",
           "KimaBuildError", "FEInstabilityError"]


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


class KimaClampedError(KimaValueError):
    """A steady operating point the model cannot reach: the result would be clamped.

    Raised by ``steady_state`` / ``sweep`` when the wheel sinks to its radius or the
    carcass deflects to the rim, unless the caller passes ``allow_clamped=True``.

    Parameters
    ----------
    field : str
        The operating-point argument to change (``"load"``).
    message : str
        What was asked and what the clamped contact carries.
    result : object
        The clamped, flagged result (``SteadyResult`` or ``SweepResult``).
    """

    def __init__(self, field, message, result=None):
        self.result = result
        super().__init__(field, message)


class KimaBuildError(KimaError):
    """Building an artefact failed (e.g. compiling the FMU's native binary); the message says why."""


class FEInstabilityError(KimaError):
    """An explicit FE run went unstable (NaN, inverted element, energy blow-up).

    Parameters
    ----------
    step : int
        Step at which the run stopped.
    time : float
        Simulated time [s] of that step.
    element : int
        Index of the offending element (-1 if unknown).
    reason : str
        What was detected.
    history : dict or None
        The history rows recorded up to the stop (also on disk if the run wrote files).
    """

    def __init__(self, step, time, element, reason, history=None):
        self.step, self.time, self.element, self.reason = step, time, element, reason
        self.history = history or {}
        super().__init__(f"FE run unstable at step {step}, t = {time:.6e} s, element "
                         f"{element}: {reason}")

