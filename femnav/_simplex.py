"""Geometry of simplices shared by the mesh, field and path layers (no femnav imports)."""

from __future__ import annotations

import numpy as np

__all__ = ["safe_inv"]


def safe_inv(J):
    """Inverses of ``J : (n, d, d)`` (columns: simplex edges); NaN where the simplex
    has (relatively) zero volume."""
    det = np.linalg.det(J)
    scale = np.prod(np.linalg.norm(J, axis=1), axis=1)
    ok = np.abs(det) > 1e-12 * scale
    out = np.full(J.shape, np.nan)
    out[ok] = np.linalg.inv(J[ok])
    return out
