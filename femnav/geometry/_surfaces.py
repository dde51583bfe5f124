"""Exact curved surfaces of 3D primitives (:class:`Surface`) and the generalised
winding number of a closed triangle surface (point-in-solid for file meshes)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._parts import _tup

__all__ = ["Surface", "winding_number"]


@dataclass(frozen=True)
class Surface:
    """A curved surface ``{c + M u : u on a canonical surface}``.

    ``kind`` is ``"sphere"`` (``|u| = 1``), ``"cylinder"`` (``|u_xy| = 1``,
    ``|u_z| ≤ 1``, flat caps) or ``"capsule"`` (distance 1 from the segment
    ``u_z ∈ [−length, length]`` of the u_z axis).
    """

    kind: str
    center: tuple
    matrix: tuple
    length: float = 0.0

    def transformed(self, A, b):
        """Image under ``x -> A x + b``."""
        c, M = np.asarray(self.center), np.asarray(self.matrix)
        return Surface(self.kind, _tup(A @ c + b), _tup(A @ M), self.length)

    def _canon(self, x):
        c, M = np.asarray(self.center), np.asarray(self.matrix)
        return np.linalg.solve(M, (np.atleast_2d(x) - c).T).T

    def _axis_point(self, u):
        """Nearest point of the canonical axis (sphere: the origin) to ``u : (N, 3)``."""
        q = np.zeros_like(u)
        if self.kind != "sphere":
            q[:, 2] = np.clip(u[:, 2], -self.length, self.length) if self.kind == "capsule" \
                else u[:, 2]
        return q

    def inside(self, x):
        """``(N,) bool``: points ``x : (N, 3)`` in the solid bounded by the surface."""
        u = self._canon(x)
        r = np.linalg.norm(u - self._axis_point(u), axis=1)
        ok = r <= 1.0
        return ok & (np.abs(u[:, 2]) <= 1.0) if self.kind == "cylinder" else ok

    def residual(self, x):
        """Distance from the surface in canonical units, ``x : (N, 3)`` → ``(N,)``."""
        u = self._canon(x)
        return np.abs(np.linalg.norm(u - self._axis_point(u), axis=1) - 1.0)

    def project(self, x):
        """Radial projection of ``x : (N, 3)`` onto the (curved part of the) surface."""
        u = self._canon(x)
        q = self._axis_point(u)
        d = u - q
        u = q + d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        return u @ np.asarray(self.matrix).T + np.asarray(self.center)

    def curved(self, normals):
        """Which facets with unit ``normals : (F, 3)`` lie on the curved part
        (False for the flat caps of a cylinder) → ``(F,) bool``."""
        if self.kind != "cylinder":
            return np.ones(len(normals), bool)
        nu = normals @ np.asarray(self.matrix)
        nu /= np.linalg.norm(nu, axis=1, keepdims=True)
        return np.abs(nu[:, 2]) < 0.7


def winding_number(x, vertices, faces, chunk: int = 2_000_000) -> np.ndarray:
    """Generalised winding number of a closed triangle surface at points.

    Parameters
    ----------
    x : (N, 3) float
    vertices : (n, 3) float
    faces : (m, 3) int
        Outward oriented.

    Returns
    -------
    (N,) float
        ≈ 1 inside, ≈ 0 outside.
    """
    x = np.atleast_2d(np.asarray(x, float))
    out = np.zeros(len(x))
    tri = vertices[faces]
    step = max(1, chunk // max(len(faces), 1))
    for s in range(0, len(x), step):
        a, b, c = (tri[None, :, k] - x[s:s + step, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("nfk,nfk->nf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("nfk,nfk->nf", a, b) * lc
               + np.einsum("nfk,nfk->nf", b, c) * la + np.einsum("nfk,nfk->nf", c, a) * lb)
        out[s:s + step] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out
