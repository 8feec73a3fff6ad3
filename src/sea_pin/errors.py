"""Exceptions raised by sea_pin.

Every exception derives from :class:`SeaPinError` and, where it fits, from the
matching built-in exception, so ``except ValueError`` keeps working for users
who do not know about sea_pin. Messages name the bad value, what was expected
and how to fix it.

Each class carries the exit code the ``sea-pin`` command ends with when it is
raised (:attr:`SeaPinError.exit_code`): 2 for bad input, 3 for a simulation that
diverged, so the command line maps errors to codes with one rule.
"""

from __future__ import annotations


class SeaPinError(Exception):
    """Root of all sea_pin errors.

    Attributes:
        exit_code: Exit code of the ``sea-pin`` command that ends with this error.
    """

    exit_code = 2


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


class OutputExistsError(SeaPinError, FileExistsError):
    """An output folder or file exists and may not be replaced."""


class MissingDependencyError(SeaPinError, ImportError):
    """An optional part of sea_pin needs a package that is not installed.

    The message names the module and the command that installs it
    (``pip install 'sea_pin[extra]'``).
    """


class ConvergenceError(SeaPinError, ArithmeticError):
    """An iterative solver (e.g. the periodic-orbit shooting Newton) did not converge."""


class DivergenceError(SeaPinError, ArithmeticError):
    """A simulation produced a non-finite or exploding state.

    Attributes:
        time: Simulated time [s] of the step at which divergence was detected.
        state: The offending state vector (may contain NaN).
    """

    exit_code = 3

    def __init__(self, message: str, time: float, state: object) -> None:
        super().__init__(message)
        self.time = time
        self.state = state

    def __reduce__(self) -> tuple[object, ...]:
        # pickled with its time and state (checkpoints and worker processes carry these errors)
        return (type(self), (str(self), self.time, self.state))


class GeneratorDivergenceError(DivergenceError, ConfigurationError):
    """The trajectory generator's desired motion (eq. 16) grew without bound.

    Raised when some ``|q_d - q*|`` or ``|dq_d|`` reaches the divergence bound, e.g.
    for a strongly negative ``xi`` with an amplitude target the motion never settles
    at. It is a :class:`DivergenceError` (exit code 3, like a plant divergence) and,
    because the fix is a different schedule, also a :class:`ConfigurationError`.

    Attributes:
        time: Time [s] of the generator step that reached the bound.
        state: The desired link position q_d [rad] at that step, shape (n,).
    """


def describe(error: BaseException) -> str:
    """One line for an error kept in a record (a run's ``reason``, a report's problem): type and message."""
    return f"{type(error).__name__}: {error}"
