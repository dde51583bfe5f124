"""The C-space field: V, ∇V and u* at poses (x, y, θ)."""


from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field import NavigationField
from ..pde import NavigationProblem
from ._mesh import CSpaceMesh
from ._space import CSpace, _poses

__all__ = ["CSpaceField"]


@dataclass(frozen=True, eq=False)
class CSpaceField:
    """V, ∇V and u* at poses ``(x, y, θ)`` (θ taken modulo 2π).

    Attributes
    ----------
    cspace : CSpace
    mesh : CSpaceMesh
    problem : NavigationProblem
    V : (n_red,) float
        V at the reduced DOFs.
    nav : NavigationField
        The field on the unreduced mesh in scaled coordinates ``z = (x, y, ℓ_θ θ)``.
    info : dict
    """

    cspace: CSpace
    mesh: CSpaceMesh
    problem: NavigationProblem
    V: np.ndarray
    nav: NavigationField
    info: dict

    def _eval(self, poses, fn):
        p, single = _poses(poses)
        out = fn(self.cspace.to_scaled(p))
        return out[0] if single else out

    def value(self, poses):
        """V at ``poses : (N, 3)`` → ``(N,)`` (NaN outside the domain)."""
        return self._eval(poses, self.nav.value)

    def gradient(self, poses, scaled=False, smooth=True):
        """∇V ``(N, 3)``: ``(∂V/∂x, ∂V/∂y, ∂V/∂θ)``, or ∂/∂s (``scaled``)."""
        def f(z):
            g = self.nav.gradient(z, smooth=smooth)
            if not scaled:
                g[:, 2] *= self.cspace.ell
            return g
        return self._eval(poses, f)

    def control(self, poses, scaled=False):
        """u* = −R⁻¹∇V ``(N, 3)``: rates ``(ẋ, ẏ, θ̇)`` (``(ẋ, ẏ, ṡ)`` when ``scaled``)."""
        def f(z):
            u = self.nav.control(z)
            if not scaled:
                u[:, 2] /= self.cspace.ell
            return u
        return self._eval(poses, f)

    def label(self, poses, return_node=False):
        """Mesh classification of poses (see :meth:`CSpaceMesh.label_at`)."""
        return self.mesh.label_at(poses, return_node)

    def descend(self, poses, **kwargs):
        """Gradient-flow paths; see :func:`femnav.cspace_paths.descend`."""
        from ._paths import descend

        return descend(self, poses, **kwargs)

    def rollout(self, poses, **kwargs):
        """Closed-loop stochastic rollouts; see :func:`femnav.cspace_paths.rollout`."""
        from ._paths import rollout

        return rollout(self, poses, **kwargs)


# -- paths ----------------------------------------------------------------------
