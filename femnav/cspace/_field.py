"""The C-space field: V, ∇V and u* at poses (x, y, θ)."""


from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ProblemError
from ..field import NavigationField
from ..pde import NavigationProblem, make_basis
from ._mesh import CSpaceMesh
from ._space import CSpace, _poses

__all__ = ["CSpaceField"]


@dataclass(frozen=True, eq=False)
class _PeriodicField(NavigationField):
    """NavigationField on the unreduced mesh with the periodic recovered gradient."""

    cmesh: object = None

    @cached_property
    def locator(self):
        return self.cmesh.locator

    @cached_property
    def nodal_gradient(self):
        return self.cmesh.periodic_gradient(self.V[: self.cmesh.n_theta * self.cmesh.n2])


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

    @classmethod
    def from_values(cls, mesh: CSpaceMesh, problem, V: np.ndarray, info: dict | None = None, *,
                    basis=None) -> "CSpaceField":
        """The field of reduced nodal values ``V : (n_red,)`` on ``mesh`` (no solve).

        Parameters
        ----------
        mesh : CSpaceMesh
        problem : NavigationProblem
            Or a stored problem (a loaded field); its world is ``mesh.cspace``.
        V : (n_red,) float
        info : dict, optional
        basis : skfem.CellBasis, optional
            The P1 basis of ``mesh.wmesh`` (made when not given).
        """
        V = np.asarray(V, float)
        if V.shape != (mesh.P.shape[1],):
            raise ProblemError(f"V has shape {V.shape}; the mesh has {mesh.P.shape[1]} reduced "
                               "DOFs")
        info = {} if info is None else info
        basis = make_basis(mesh.wmesh, 1) if basis is None else basis
        nav = _PeriodicField(problem=problem, wmesh=mesh.wmesh, basis=basis, V=mesh.P @ V,
                             info=info, G=problem.G, cmesh=mesh)
        return cls(mesh.cspace, mesh, problem, V, nav, info)

    def _eval(self, poses, fn):
        p, single = _poses(poses)
        out = fn(self.cspace.to_scaled(p))
        return out[0] if single else out

    def _unscale(self, g, scaled):
        """∂/∂s → ∂/∂θ (θ-column times ℓ) of gradients ``(N, 3)``."""
        if not scaled:
            g[:, 2] *= self.cspace.ell
        return g

    @property
    def lam(self) -> float:
        return self.problem.lam

    def value(self, poses) -> np.ndarray:
        """V at ``poses : (N, 3)`` → ``(N,)`` (a float for one pose; NaN outside the domain)."""
        return self._eval(poses, self.nav.value)

    def desirability(self, poses) -> np.ndarray:
        """Ψ = exp(−V/λ) at ``poses : (N, 3)`` → ``(N,)`` (NaN outside the domain)."""
        return np.exp(-self.value(poses) / self.lam)

    def gradient(self, poses, scaled: bool = False, smooth: bool = True) -> np.ndarray:
        """∇V ``(N, 3)``: ``(∂V/∂x, ∂V/∂y, ∂V/∂θ)``, or ∂/∂s (``scaled``)."""
        return self._eval(poses, lambda z: self._unscale(self.nav.gradient(z, smooth=smooth),
                                                         scaled))

    def value_and_gradient(self, poses, scaled: bool = False):
        """V ``(N,)`` and ∇V ``(N, 3)`` (as :meth:`gradient`) at ``poses : (N, 3)``,
        locating the poses once."""
        p, single = _poses(poses)
        v, g = self.nav.value_and_gradient(self.cspace.to_scaled(p))
        g = self._unscale(g, scaled)
        return (v[0], g[0]) if single else (v, g)

    def control(self, poses, scaled: bool = False) -> np.ndarray:
        """u* = −R⁻¹∇V ``(N, 3)``: rates ``(ẋ, ẏ, θ̇)`` (``(ẋ, ẏ, ṡ)`` when ``scaled``)."""
        def f(z):
            u = self.nav.control(z)
            if not scaled:
                u[:, 2] /= self.cspace.ell
            return u
        return self._eval(poses, f)

    def contains(self, poses) -> np.ndarray:
        """Whether ``poses : (N, 3)`` are in the free C-space (exact: no contact, not in
        the goal, inside the domain) → ``(N,) bool`` (a bool for one pose)."""
        p, single = _poses(poses)
        out = (self.cspace.classify(p) < 0) & self.nav.contains(self.cspace.to_scaled(p))
        return bool(out[0]) if single else out

    def label(self, poses, return_node=False):
        """Mesh classification of poses (see :meth:`CSpaceMesh.label_at`)."""
        return self.mesh.label_at(poses, return_node)

    def descend(self, poses, **kwargs):
        """Gradient-flow paths with exact certificates; see :func:`femnav.cspace.descend`."""
        from ._paths import descend

        return descend(self, poses, **kwargs)

    def simulate(self, poses, **kwargs):
        """Closed-loop stochastic rollouts; see :func:`femnav.cspace.simulate`."""
        from ._paths import simulate

        return simulate(self, poses, **kwargs)

    rollout = simulate  # the former name

    def save(self, path):
        """Write the field atomically; returns the path.

        ``.npz``: femnav's own file, read back by :func:`femnav.load_field` as a
        CSpaceField (mesh, values, the problem's plain parameters and the C-space's
        polygons, so ``contains``, ``descend`` and ``simulate`` work without the
        original shapes). ``.vtu``/``.vtk``/``.xdmf``: :meth:`NavigationField.save`
        of :attr:`nav` for ParaView — the unreduced extruded tetrahedral mesh in
        scaled coordinates ``(x, y, ℓ_θ θ)`` (layers 0..n_theta, the seam layer
        θ = 2π repeating θ = 0), ∇V with ∂/∂s.
        """
        from ..io import save_field, save_npz

        if str(path).lower().endswith(".npz"):
            return save_npz(self, path)
        return save_field(self.nav, path)
