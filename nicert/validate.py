"""Validators of scalar and array arguments shared by several modules (named errors)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.errors import NonFiniteError, ParameterError

__all__ = ["positive_frequencies", "positive_int"]


def positive_frequencies(name: str, value: Any) -> NDArray[np.float64]:
    """``value`` as a 1-D array of finite positive frequencies (rad/s).

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : float or array_like
        The frequencies.

    Raises
    ------
    NonFiniteError
        If a frequency is NaN or infinite.
    ParameterError
        If a frequency is not positive.
    """
    w = np.atleast_1d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(w)):
        raise NonFiniteError(f"argument {name!r}: frequencies must be finite")
    if np.any(w <= 0):
        raise ParameterError(f"argument {name!r}: frequencies must be positive")
    return w


def positive_int(name: str, value: Any) -> int:
    """``value`` as a positive ``int`` (booleans refused).

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : object
        The candidate.

    Raises
    ------
    ParameterError
        If ``value`` is not a positive integer.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(f"argument {name!r}: must be a positive integer")
    return value
