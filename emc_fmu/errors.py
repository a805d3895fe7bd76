"""Exceptions and argument checks shared by every model (standard library only).

Every error names the offending quantity, the value received and what was expected,
so that a message reaching an FMI log or a terminal is enough to fix the call.
"""

from __future__ import annotations

import math


class ModelError(ValueError):
    """Base class of the errors raised by the plain models."""


class ParameterError(ModelError):
    """A model parameter (time constant, gain, eigenvalue, limit...) is out of range."""


class InputError(ModelError):
    """A run-time input (measurement, reference, voltage...) is not usable."""


class TimingError(ModelError):
    """A time or interval is non-finite, non-positive or out of order."""


def require_finite(name: str, value: float, error: type[ModelError] = InputError) -> float:
    """Return ``value`` as a float, or raise ``error`` if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} = {value!r}: expected a finite number") from None
    if not math.isfinite(x):
        raise error(f"{name} = {x!r}: expected a finite number")
    return x


def require_positive(name: str, value: float, error: type[ModelError] = ParameterError) -> float:
    """Return ``value`` as a float, or raise ``error`` unless it is finite and > 0."""
    x = require_finite(name, value, error)
    if x <= 0.0:
        raise error(f"{name} = {x!r}: expected a finite value > 0")
    return x


def require_non_negative(name: str, value: float, error: type[ModelError] = ParameterError) -> float:
    """Return ``value`` as a float, or raise ``error`` unless it is finite and >= 0."""
    x = require_finite(name, value, error)
    if x < 0.0:
        raise error(f"{name} = {x!r}: expected a finite value >= 0")
    return x


def require_negative(name: str, value: float, error: type[ModelError] = ParameterError) -> float:
    """Return ``value`` as a float, or raise ``error`` unless it is finite and < 0
    (a continuous-time eigenvalue in the open left half plane)."""
    x = require_finite(name, value, error)
    if x >= 0.0:
        raise error(f"{name} = {x!r}: expected a continuous-time eigenvalue < 0 (rad/s)")
    return x


def require_interval(name: str, value: float) -> float:
    """Return a sampling/communication interval in seconds, or raise :class:`TimingError`."""
    return require_positive(name, value, TimingError)
