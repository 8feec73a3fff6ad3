"""Exceptions raised by sea_pin.

Every exception derives from :class:`SeaPinError` and, where it fits, from the
matching built-in exception, so ``except ValueError`` keeps working for users
who do not know about sea_pin. Messages name the bad value, what was expected
and how to fix it.
"""

from __future__ import annotations


class SeaPinError(Exception):
    """Root of all sea_pin errors."""


class DimensionError(SeaPinError, ValueError):
    """An array has the wrong shape or length."""


class ParameterError(SeaPinError, ValueError):
    """A parameter has a value outside its admissible range."""


class RobotModelError(SeaPinError, ValueError):
    """The robot description cannot be used by the flexible-joint model."""


class RobotFileError(SeaPinError, FileNotFoundError):
    """A URDF, parameter or experiment file is missing or unreadable."""


class ConfigurationError(SeaPinError, ValueError):
    """An experiment or schedule is inconsistent."""


class ConvergenceError(SeaPinError, ArithmeticError):
    """An iterative solver (e.g. the periodic-orbit shooting Newton) did not converge."""


class DivergenceError(SeaPinError, ArithmeticError):
    """A simulation produced a non-finite or exploding state.

    Attributes:
        time: Simulated time [s] of the step at which divergence was detected.
        state: The offending state vector (may contain NaN).
    """

    def __init__(self, message: str, time: float, state: object) -> None:
        super().__init__(message)
        self.time = time
        self.state = state
