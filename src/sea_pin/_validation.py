"""The single place where user-supplied arrays and numbers are converted and checked."""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import DimensionError, ParameterError, SeaPinError

#: Float arrays of any shape (dtype float64 at run time).
FloatArray = NDArray[Any]


def as_vector(
    value: ArrayLike, n: int, name: str, *, broadcast: bool = True, allow_inf: bool = False
) -> FloatArray:
    """Return ``value`` as a read-only float vector of length ``n``.

    Args:
        value: Scalar or sequence.
        n: Expected length.
        name: Name used in error messages.
        broadcast: Whether a scalar is repeated ``n`` times.
        allow_inf: Whether +-inf entries are accepted (e.g. "no limit").

    Raises:
        DimensionError: If the length is not ``n``.
        ParameterError: If an entry is not finite.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}={value!r} is not numeric; expected {n} numbers") from exc
    if arr.ndim == 0 and broadcast:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise DimensionError(
            f"{name} has shape {arr.shape}, expected ({n},): give one value per joint ({n} joints)"
        )
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if np.any(bad):
        raise ParameterError(f"{name}={arr.tolist()} contains non-finite values")
    arr.setflags(write=False)
    return arr


def as_positive_vector(
    value: ArrayLike,
    n: int,
    name: str,
    *,
    allow_zero: bool = False,
    allow_inf: bool = False,
    unit: str = "",
) -> FloatArray:
    """Like :func:`as_vector`, and every entry must be positive (or zero if allowed)."""
    arr = as_vector(value, n, name, allow_inf=allow_inf)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        what = "non-negative" if allow_zero else "positive"
        unit_txt = f" [{unit}]" if unit else ""
        raise ParameterError(
            f"{name}={arr.tolist()}{unit_txt}: entries {np.flatnonzero(bad).tolist()} must be "
            f"{what}; fix the parameter file or the command-line value"
        )
    return arr


def as_ranges(value: ArrayLike, n: int, name: str, unit: str, *, positive: bool = False,
              fix: str = "fix the parameter file") -> FloatArray:
    """Per-joint ranges [lo, hi] as a read-only (n, 2) array; one pair is used for every joint.

    Args:
        value: One pair, or one pair per joint.
        n: Number of joints.
        name: Name in messages.
        unit: Unit of the values, for messages.
        positive: The ranges must be finite with 0 < lo (else -inf/inf are an unbounded side).
        fix: How to fix a bad value (ends the message).

    Raises:
        DimensionError: Neither shape (2,) nor (n, 2).
        ParameterError: Not numeric, NaN entries, a row with lo >= hi, or (``positive``) an
            infinite or non-positive bound.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}={value!r} is not numeric; expected [lo, hi] pairs [{unit}]") from exc
    if arr.shape == (2,):
        arr = np.tile(arr, (n, 1))
    if arr.shape != (n, 2):
        raise DimensionError(
            f"{name} has shape {arr.shape}, expected ({n}, 2): one [lo, hi] pair [{unit}] per joint, "
            "or a single pair for all"
        )
    bad = np.isnan(arr).any(axis=1) | ~(arr[:, 0] < arr[:, 1])
    if positive:
        bad |= ~np.isfinite(arr).all(axis=1) | (arr[:, 0] <= 0)
    if np.any(bad):
        rule = "0 < low < high (finite)" if positive else "lo < hi (-inf/inf for an unbounded side)"
        raise ParameterError(
            f"{name}={arr.tolist()}: rows {np.flatnonzero(bad).tolist()} must be [lo, hi] with "
            f"{rule} [{unit}]; {fix}"
        )
    arr.setflags(write=False)
    return arr


def as_scalar(value: object, name: str, *, positive: bool = False, integer: bool = False,
              allow_zero: bool = False, unit: str = "", error: type[SeaPinError] = ParameterError) -> float:
    """Return ``value`` as a finite float (an int when ``integer``), after checking its type.

    Booleans and strings are refused: an experiment file's ``true`` or ``"5"`` is not a number.

    Args:
        value: The value given.
        name: Its name in the message.
        positive: It must be > 0 (>= 0 with ``allow_zero``).
        integer: It must be a whole number (returned as an int).
        allow_zero: With ``positive``: zero is accepted too.
        unit: Its unit, for the message (e.g. "s").
        error: The exception class raised.

    Raises:
        ``error``: Naming the value and the kind of number expected.
    """
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    try:
        x = float(value) if ok else math.nan  # type: ignore[arg-type]
    except OverflowError:  # an int beyond the float range
        x = math.inf
    low = positive and (x < 0 if allow_zero else x <= 0)
    if not ok or not math.isfinite(x) or low or (integer and x != int(x)):
        sign = ("a non-negative " if allow_zero else "a positive ") if positive else "a "
        kind = sign + ("integer" if integer else "finite number")
        raise error(f"{name}={value!r}: expected {kind}" + (f" [{unit}]" if unit else ""))
    return int(x) if integer else x


def parse_float_list(text: str, name: str) -> list[float]:
    """Parse ``"1,2.5,3"`` into floats, with an error that names the flag."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ParameterError(
            f"{name}={text!r} is not a comma-separated list of numbers, e.g. 7.0,2.4"
        ) from exc


def frozen(arr: Sequence[float] | FloatArray) -> FloatArray:
    """Return a read-only float copy of ``arr``."""
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest of ``choices`` (difflib), or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def reject_unknown(
    keys: Iterable[str],
    known: Iterable[str],
    where: str,
    *,
    what: str = "key",
    error: type[SeaPinError] = ParameterError,
) -> None:
    """Raise ``error`` naming every key of ``keys`` that is not in ``known``, with a suggestion.

    Args:
        keys: Keys found in the user's file or mapping.
        known: Keys that are allowed there.
        where: Where they were found, e.g. ``"ur10.toml: [sea]"`` (starts the message).
        what: What a key is called in the message (``"key"``, ``"table"``).
        error: Exception class to raise (a :class:`SeaPinError` subclass).
    """
    allowed = sorted(set(known))
    unknown = [k for k in keys if k not in allowed]
    if unknown:
        each = "; ".join(f"{k!r}{did_you_mean(k, allowed)}" for k in unknown)
        plural = "s" if len(unknown) > 1 else ""
        raise error(
            f"{where}: unknown {what}{plural} {each}. Known {what}s: {allowed}; fix the spelling or remove it"
        )


def finite_or_none(x: Any) -> float | None:
    """``x`` as a float, or ``None`` when it is ``None``, NaN or infinite (an undefined number)."""
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None
