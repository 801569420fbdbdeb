"""Input checks shared by the public API: precise errors instead of crashes deep inside."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


def _as_float(value: ArrayLike, name: str, shape: str) -> NDArray[np.float64]:
    """``value`` as a float array; TypeError naming ``name`` for non-numeric or complex data."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value  # what asarray would return; the checks below cost more than the data
    try:
        complex_values = np.iscomplexobj(value)
        arr = None if complex_values else np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array of shape {shape}: {exc}") from None
    if arr is None:
        raise TypeError(f"{name} must be a real numeric array of shape {shape}, got complex values")
    return arr


def as_points(
    value: ArrayLike, dim: int, name: str, *, allow_nan: bool = True, rows: int | None = None
) -> NDArray[np.float64]:
    """Return ``value`` as a float (k, dim) array or raise a ValueError naming ``name``.

    Args:
        value: array-like of shape (k, dim).
        dim: required number of columns.
        name: argument name used in error messages.
        allow_nan: accept NaN entries (unseen markers); infinities are always rejected
            when ``allow_nan`` is False.
        rows: required number of rows, if fixed.
    """
    arr = _as_float(value, name, f"(k, {dim})")
    if arr.ndim != 2 or arr.shape[1] != dim:
        expected = f"({rows if rows is not None else 'k'}, {dim})"
        raise ValueError(f"{name} must have shape {expected}, got {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise ValueError(f"{name} must have shape ({rows}, {dim}), got {arr.shape}")
    if not allow_nan and not all_finite(arr):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def as_vector(value: ArrayLike, size: int, name: str, *, finite: bool = True) -> NDArray[np.float64]:
    """Return ``value`` as a float (size,) array or raise a ValueError naming ``name``."""
    arr = _as_float(value, name, f"({size},)")
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if finite and not all_finite(arr):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _number(value: float, name: str) -> float:
    """``value`` as a float; TypeError naming ``name`` for no number (a string is none)."""
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be a number, got the string {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None


def finite(value: float, name: str) -> float:
    """Return ``value`` as a float if finite, else raise ValueError (TypeError for no number)
    naming ``name``."""
    v = _number(value, name)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _finite(value: float, name: str, zero: bool) -> float:
    """``value`` as a float, finite and > 0 (or >= 0 with ``zero``); TypeError for no number,
    ValueError otherwise, naming ``name``."""
    v = _number(value, name)
    if not np.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise ValueError(f"{name} must be finite and {'>=' if zero else '>'} 0, got {value!r}")
    return v


def positive(value: float, name: str) -> float:
    """Return ``value`` as a float if finite and > 0, else raise ValueError naming ``name``."""
    return _finite(value, name, zero=False)


def nonnegative(value: float, name: str) -> float:
    """Return ``value`` as a float if finite and >= 0, else raise ValueError naming ``name``."""
    return _finite(value, name, zero=True)


def count(value: int, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int if it is a whole number (``30`` or ``30.0``) >= ``minimum``,
    else raise (TypeError for anything else, ValueError for too small) naming ``name``."""
    whole = isinstance(value, (int, np.integer)) or (
        isinstance(value, (float, np.floating)) and float(value).is_integer())
    if isinstance(value, bool) or not whole:
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def check_shape(arr: NDArray[np.float64], shape: tuple[int | None, ...], name: str) -> None:
    """Raise a ValueError naming ``name`` unless ``arr.shape`` matches ``shape`` (None: any
    length). For the arguments of compiled kernels, which do not check their indices."""
    got = arr.shape
    if len(got) == len(shape):
        # (a plain loop: a generator and any() cost twice as much, 15 times a tick)
        for want, have in zip(shape, got, strict=True):
            if want is not None and want != have:
                break
        else:
            return
    want_s = ", ".join("·" if s is None else str(s) for s in shape)
    raise ValueError(f"{name} must have shape ({want_s}), got {got}")


@numba.njit(cache=True, error_model="numpy")
def all_finite(arr: NDArray[np.float64]) -> bool:
    """``np.isfinite(arr).all()`` for a float array of any shape, compiled: numpy's ufunc and
    reduction cost 2 µs on a 7-vector, several times a tick."""
    for v in arr.flat:  # noqa: SIM110 - numba compiles no generator into all()
        if not np.isfinite(v):
            return False
    return True
