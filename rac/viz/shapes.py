"""Triangle meshes for the viewer: a tube along a polyline (paths and traces).

WebGL draws lines one pixel wide whatever their ``linewidth``, which is hard to
see next to an arm; a thin tube is visible at any zoom.
"""

from __future__ import annotations

import numpy as np


def tube(points: np.ndarray, radius: float, sides: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (K·sides, 3) and triangles (2·(K-1)·sides, 3) of a tube around a polyline.

    Args:
        points: (K, 3) polyline, m; K >= 2 (repeated points are dropped).
        radius: tube radius, m.
        sides: polygon sides of the cross-section.

    Returns:
        ``(vertices float32, faces uint32)``, empty arrays if fewer than 2 distinct points.

    For a path whose best-fit plane's normal a is far from every tangent T (a planar
    path), the cross-section axes are T × a and T × (T × a), computed at once; otherwise
    they are carried along the curve by parallel transport (the normal re-projected
    orthogonal to each new tangent), so that the tube does not twist.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(P) >= 2:
        keep = np.ones(len(P), bool)
        keep[1:] = np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9
        P = P[keep]
    K = len(P)
    if K < 2:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    T = np.empty_like(P)
    T[1:-1] = P[2:] - P[:-2]
    T[0], T[-1] = P[1] - P[0], P[-1] - P[-2]
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    ang = 2 * np.pi * np.arange(sides) / sides
    cs, sn = np.cos(ang), np.sin(ang)
    # fast path: the normal of the points' best-fit plane is far from every tangent (a planar
    # path such as a circle): cross-section frames (T × a, T × (T × a)), twist-free in that case
    if K >= 3:
        a = np.linalg.svd(P - P.mean(axis=0))[2][-1]
    else:
        a = np.eye(3)[int(np.argmin(np.abs(T[0])))]
    if np.max(np.abs(T @ a)) < 0.9:
        N = np.cross(T, a)
        N /= np.linalg.norm(N, axis=1, keepdims=True)
        B = np.cross(T, N)
        V = P[:, None, :] + radius * (cs[None, :, None] * N[:, None, :] + sn[None, :, None] * B[:, None, :])
        return V.reshape(-1, 3).astype(np.float32), _faces(K, sides)
    # general path: frames carried by parallel transport
    a = np.eye(3)[int(np.argmin(np.abs(T[0])))]
    n = np.cross(T[0], a)
    n /= np.linalg.norm(n)
    V = np.empty((K, sides, 3))
    for k in range(K):
        n = n - (n @ T[k]) * T[k]
        nn = np.linalg.norm(n)
        if nn < 1e-9:  # tangent turned onto the normal: restart the frame
            a = np.eye(3)[int(np.argmin(np.abs(T[k])))]
            n = np.cross(T[k], a)
            nn = np.linalg.norm(n)
        n = n / nn
        b = np.cross(T[k], n)
        V[k] = P[k] + radius * (cs[:, None] * n + sn[:, None] * b)
    return V.reshape(-1, 3).astype(np.float32), _faces(K, sides)


def _faces(K: int, sides: int) -> np.ndarray:
    i = np.arange(K - 1)[:, None] * sides
    j = np.arange(sides)[None, :]
    j1 = (j + 1) % sides
    a0, a1, b0, b1 = i + j, i + j1, i + sides + j, i + sides + j1
    F = np.concatenate([np.stack([a0, b0, a1], -1), np.stack([a1, b0, b1], -1)], axis=1).reshape(-1, 3)
    return F.astype(np.uint32)
