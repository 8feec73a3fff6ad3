"""Bounds on the work and memory a run may take, checked before anything is allocated.

A stiffness of 1e30 Nm/rad needs ~1e13 RK4 substeps per 1 ms sample, a duration of 1e9 s a
trillion samples, a 100000 x 100000 sweep ten billion runs: each would grow until the
machine kills it. The engine estimates the work (RK4 steps x samples x systems) and the
memory of the time series it keeps, and refuses with one line that names the value, the
estimate and the fix when either exceeds the limits of :func:`limits` — sized for a laptop
and configurable through the environment variables ``SEA_PIN_MAX_WORK`` (RK4 system-steps per
run or sweep) and ``SEA_PIN_MAX_MEMORY`` (bytes of kept time series).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

from .errors import ConfigurationError, ParameterError

#: Default largest number of RK4 system-steps (plant and generator) of one run or sweep:
#: about an hour on one core of a 2020s laptop.
MAX_WORK = 5e8

#: Default largest memory of the time series a run keeps [bytes].
MAX_MEMORY = 2 * 1024**3


class Limits(NamedTuple):
    """Largest work (RK4 system-steps) and kept memory [bytes] of one run or sweep."""

    work: float
    memory: float


def _env(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name}={text!r} must be a positive number")
    return value


def limits() -> Limits:
    """The limits in force: :data:`MAX_WORK`, :data:`MAX_MEMORY` or the environment's overrides."""
    return Limits(_env("SEA_PIN_MAX_WORK", MAX_WORK), _env("SEA_PIN_MAX_MEMORY", MAX_MEMORY))


def samples(duration: float, dt: float) -> int:
    """Sample periods of a run, round(duration / dt), after checking both are sane.

    Raises:
        ConfigurationError: A duration that is not a positive finite number of seconds, or one
            whose sample count alone exceeds the work limit.
    """
    if not isinstance(duration, int | float) or not math.isfinite(duration) or duration <= 0:
        raise ConfigurationError(f"duration={duration!r} must be a positive number of seconds")
    steps = duration / dt
    if steps > limits().work:
        raise ConfigurationError(
            f"duration={duration:g} s is {steps:.3g} controller samples at {1 / dt:g} Hz, above the "
            f"work limit of {limits().work:.3g} steps; choose a shorter duration (or raise SEA_PIN_MAX_WORK)"
        )
    return max(1, int(round(steps)))


def check_work(what: str, steps: float, fix: str) -> None:
    """Refuse a job of ``steps`` RK4 system-steps above the work limit.

    Args:
        what: What the estimate is of, e.g. "the plant of 1 run x 10001 samples x 4 substeps".
        steps: The estimate.
        fix: How to make it smaller (named options).
    """
    limit = limits().work
    if not steps <= limit:
        raise ConfigurationError(
            f"{what} needs {steps:.3g} RK4 steps, above the work limit of {limit:.3g}; {fix} "
            "(or raise SEA_PIN_MAX_WORK)"
        )


def check_memory(what: str, nbytes: float, fix: str) -> None:
    """Refuse to keep ``nbytes`` of time series above the memory limit."""
    limit = limits().memory
    if not nbytes <= limit:
        raise ConfigurationError(
            f"{what} would keep {nbytes / 1024**2:.3g} MiB of time series, above the limit of "
            f"{limit / 1024**2:.3g} MiB; {fix} (or raise SEA_PIN_MAX_MEMORY)"
        )
