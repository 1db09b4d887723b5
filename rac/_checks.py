"""Argument checks shared by the modules: shapes, finiteness, ranges, positive definiteness.

Every check raises a :class:`rac.errors.RacError` subclass (which also inherits
``ValueError``) whose message names the argument, the value given and what is
allowed, in the form ``"<name> must be <allowed>, got <value>"``.
"""

from __future__ import annotations

import functools
import math
import operator
import warnings

import numpy as np

from .errors import ArgumentError, GainError, ShapeError  # noqa: F401 (ShapeError: for callers' bad())


def _show(value) -> str:
    """A short rendering of a bad value for a message."""
    if isinstance(value, np.ndarray):
        if value.size > 8:
            return f"an array of shape {value.shape}"
        return np.array2string(value, precision=4)
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def bad(name: str, value, allowed: str, cls: type = ArgumentError) -> Exception:
    """The error for a bad argument: ``"<name> must be <allowed>, got <value>"`` (raise it)."""
    return cls(f"{name} must be {allowed}, got {_show(value)}")


def as_float(x, name: str) -> float:
    """``x`` as a Python float (NaN and inf pass), or ArgumentError if it is not a real number."""
    if isinstance(x, (bool, np.bool_)):
        raise bad(name, x, "a real number")
    try:
        return float(x)
    except (TypeError, ValueError, OverflowError):
        raise bad(name, x, "a real number") from None


def finite(x, name: str) -> float:
    """``x`` as a finite float."""
    v = as_float(x, name)
    if not math.isfinite(v):
        raise bad(name, x, "a finite number")
    return v


def positive(x, name: str, *, allow_inf: bool = False, what: str = "") -> float:
    """``x`` as a float > 0 (finite unless ``allow_inf``); ``what`` is appended to the allowed range."""
    v = as_float(x, name)
    if not (v > 0 and (allow_inf or math.isfinite(v))):
        raise bad(name, x, ("a number > 0" if allow_inf else "a finite number > 0") + what)
    return v


def nonnegative(x, name: str, *, what: str = "") -> float:
    """``x`` as a finite float >= 0."""
    v = as_float(x, name)
    if not (v >= 0 and math.isfinite(v)):
        raise bad(name, x, "a finite number >= 0" + what)
    return v


def in_range(x, name: str, lo: float, hi: float, *, hi_open: bool = False) -> float:
    """``x`` as a float in [lo, hi] (or [lo, hi) with ``hi_open``)."""
    v = as_float(x, name)
    if not (lo <= v and (v < hi if hi_open else v <= hi)):
        raise bad(name, x, f"in [{lo:g}, {hi:g}{')' if hi_open else ']'}")
    return v


def integer(x, name: str, minimum: int = 0) -> int:
    """``x`` as an int >= ``minimum`` (integral floats such as 3.0 accepted)."""
    if isinstance(x, (bool, np.bool_)):
        raise bad(name, x, f"an integer >= {minimum}")
    try:
        v = operator.index(x)
    except TypeError:
        try:
            f = float(x)
        except (TypeError, ValueError, OverflowError):
            raise bad(name, x, f"an integer >= {minimum}") from None
        if not (math.isfinite(f) and f == int(f)):
            raise bad(name, x, f"an integer >= {minimum}") from None
        v = int(f)
    if v < minimum:
        raise bad(name, x, f"an integer >= {minimum}")
    return v


def as_array(x, name: str) -> np.ndarray:
    """``x`` as a float array of any shape, or ShapeError if it is not numeric."""
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ShapeError(f"{name} must be an array of real numbers, got {_show(x)}") from None


def check_finite(a: np.ndarray, name: str) -> np.ndarray:
    """``a`` unchanged if all its entries are finite, else ArgumentError naming the first bad entry."""
    if not np.isfinite(a).all():
        k = int(np.flatnonzero(~np.isfinite(a.ravel()))[0])
        idx = np.unravel_index(k, a.shape) if a.ndim else ()
        where = f"[{', '.join(map(str, idx))}]" if idx else ""
        raise ArgumentError(f"{name} must be finite, got {name}{where} = {a.ravel()[k]}")
    return a


def as_vector(x, n: int, name: str, *, finite: bool = True) -> np.ndarray:
    """``x`` as a float array of shape (n,) (finite unless ``finite=False``), or ShapeError/ArgumentError."""
    a = as_array(x, name)
    if a.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {a.shape}")
    return check_finite(a, name) if finite else a


def as_matrix(x, shape: tuple[int, int], name: str) -> np.ndarray:
    """``x`` as a finite float array of the given 2-D shape, or raise ShapeError/ArgumentError."""
    a = as_array(x, name)
    if a.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {a.shape}")
    return check_finite(a, name)


def gain_matrix(x, n: int, name: str) -> np.ndarray:
    """A symmetric positive-definite (n, n) gain.

    A scalar k means k I_n, a vector of length n means diag(vector).

    Raises:
        ShapeError: wrong shape.
        GainError: not finite, not symmetric, or not positive definite.
    """
    a = as_array(x, name)
    if n < 1:
        raise ShapeError(f"{name} must be a gain on n >= 1 coordinates, got n = {n}")
    if a.ndim == 0:
        if not math.isfinite(float(a)):
            raise GainError(f"{name} must be finite, got {float(a)}")
        a = float(a) * np.eye(n)
    elif a.shape == (n,):
        a = np.diag(a)
    elif a.shape != (n, n):
        raise ShapeError(f"{name} must be a scalar, shape ({n},) or ({n}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{name} must be finite, got non-finite entries: {_show(a)}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12):
        raise GainError(f"{name} must be symmetric")
    scale = float(np.max(np.abs(a)))
    if scale == 0.0:
        raise GainError(f"{name} must be positive definite, got a zero matrix")
    try:
        eig = np.linalg.eigvalsh(a / scale) * scale  # scaled: no overflow for huge gains
    except np.linalg.LinAlgError as exc:  # pragma: no cover - eigvalsh of a finite symmetric matrix
        raise GainError(f"{name}: eigenvalues could not be computed ({exc})") from None
    if not eig[0] > 0:
        raise GainError(f"{name} must be positive definite, got smallest eigenvalue {eig[0]:.3g}")
    return a.copy()


def callable_arg(f, name: str, signature: str):
    """``f`` if it is callable, else ArgumentError."""
    if not callable(f):
        raise bad(name, f, f"a callable {signature}")
    return f


def renamed_argument(old: str, new: str):
    """Decorator: accept the keyword ``old`` as a deprecated name of ``new`` for one release
    (a DeprecationWarning names both; giving both is an ArgumentError)."""

    def deco(f):
        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            if old in kwargs:
                if new in kwargs:
                    raise ArgumentError(f"{f.__name__}() got both {new}= and {old}= (its deprecated name): give {new}=")
                warnings.warn(f"{f.__name__}({old}=...) is deprecated, use {new}= (the same value)", DeprecationWarning,
                              stacklevel=2)
                kwargs[new] = kwargs.pop(old)
            return f(*args, **kwargs)

        return wrapper

    return deco
