"""Small argument checks shared by the modules (shapes, positive definiteness)."""

from __future__ import annotations

import numpy as np

from .errors import GainError, ShapeError


def as_vector(x, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a float array of shape (n,), or raise ShapeError naming ``name``."""
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {a.shape}")
    return a


def as_matrix(x, shape: tuple[int, int], name: str) -> np.ndarray:
    """Return ``x`` as a float array of the given 2-D shape, or raise ShapeError."""
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def gain_matrix(x, n: int, name: str) -> np.ndarray:
    """A symmetric positive-definite (n, n) gain.

    A scalar k means k I_n, a vector of length n means diag(vector).

    Raises:
        ShapeError: wrong shape.
        GainError: not finite, not symmetric, or not positive definite.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = float(a) * np.eye(n)
    elif a.shape == (n,):
        a = np.diag(a)
    elif a.shape != (n, n):
        raise ShapeError(f"{name} must be a scalar, shape ({n},) or ({n}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{name} has non-finite entries")
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12):
        raise GainError(f"{name} must be symmetric")
    eig = np.linalg.eigvalsh(a)
    if eig[0] <= 0.0:
        raise GainError(f"{name} must be positive definite (smallest eigenvalue {eig[0]:.3g})")
    return a.copy()
