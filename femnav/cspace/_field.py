"""The C-space field: V, ∇V and u* at poses (x, y, θ)."""


from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ProblemError, warn_deprecated
from ..field import FieldMethods, ProblemControls
from ..fem import NavigationField
from ..problem import NavigationProblem
from ..fem import make_basis
from ._mesh import CSpaceMesh
from ._space import TWO_PI, CSpace, _poses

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
class CSpaceField(ProblemControls, FieldMethods):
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
    def from_values(cls, mesh: CSpaceMesh, problem: Any, V: np.ndarray,
                    info: dict[str, Any] | None = None, *, basis: Any = None,
                    blend: np.ndarray | None = None) -> CSpaceField:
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
        blend : (n_vertices,) float, optional
            The stored :attr:`~femnav.fem.NavigationField.vertex_blend` of a loaded field.
        """
        V = np.asarray(V, float)
        if V.shape != (mesh.P.shape[1],):
            raise ProblemError(f"V has shape {V.shape}; the mesh has {mesh.P.shape[1]} reduced "
                               "DOFs")
        info = {} if info is None else info
        basis = make_basis(mesh.wmesh, 1) if basis is None else basis
        nav = _PeriodicField(problem=problem, wmesh=mesh.wmesh, basis=basis, V=mesh.P @ V,
                             info=info, G=problem.G, cmesh=mesh, blend=blend)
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
    def dim(self) -> int:
        """3: a pose ``(x, y, θ)`` is a point."""
        return 3

    @property
    def bounds(self) -> np.ndarray:
        """``(3, 2)``: the workspace box in x and y, and θ ∈ [0, 2π]."""
        b = self.nav.bounds
        return np.array([b[0], b[1], [0.0, TWO_PI]])

    def value(self, x: ArrayLike) -> Any:
        """V at poses ``x : (N, 3)`` → ``(N,)`` (a float for one pose; NaN outside the domain)."""
        return self._eval(x, self.nav.value)

    def gradient(self, x: ArrayLike, *, smooth: bool = True, scaled: bool = False) -> Any:
        """∇V ``(N, 3)``: ``(∂V/∂x, ∂V/∂y, ∂V/∂θ)``, or ∂/∂s (``scaled``)."""
        return self._eval(x, lambda z: self._unscale(self.nav.gradient(z, smooth=smooth),
                                                     scaled))

    def value_and_gradient(self, x: ArrayLike, *, scaled: bool = False) -> tuple[Any, Any]:
        """V ``(N,)`` and ∇V ``(N, 3)`` (as :meth:`gradient`) at poses ``x : (N, 3)``,
        locating the poses once."""
        p, single = _poses(x)
        v, g = self.nav.value_and_gradient(self.cspace.to_scaled(p))
        g = self._unscale(g, scaled)
        return (v[0], g[0]) if single else (v, g)

    def control(self, x: ArrayLike, *, scaled: bool = False) -> Any:
        """u* = −R⁻¹∇V ``(N, 3)``: rates ``(ẋ, ẏ, θ̇)`` (``(ẋ, ẏ, ṡ)`` when ``scaled``)."""
        def f(z):
            u = self.nav.control(z)
            if not scaled:
                u[:, 2] /= self.cspace.ell
            return u
        return self._eval(x, f)

    def contains(self, x: ArrayLike) -> Any:
        """Whether poses ``x : (N, 3)`` are in the free C-space (exact: no contact, not in
        the goal, inside the domain) → ``(N,) bool`` (a bool for one pose)."""
        p, single = _poses(x)
        out = (self.cspace.classify(p) < 0) & self.nav.contains(self.cspace.to_scaled(p))
        return bool(out[0]) if single else out

    def label(self, poses: ArrayLike, return_node: bool = False) -> Any:
        """Mesh classification of poses (see :meth:`CSpaceMesh.label_at`)."""
        return self.mesh.label_at(poses, return_node)

    # -- the hooks of the path layer (femnav.field.Field), in scaled coordinates ------
    def domain(self) -> Any:
        """The free C-space in scaled coordinates ``(x, y, ℓ_θ θ)``
        (:class:`~femnav.cspace.CSpaceDomain`)."""
        from ._paths import CSpaceDomain

        return CSpaceDomain(self)

    def evaluate_located(self, cells: np.ndarray, bary: np.ndarray, want_grad: bool = True,
                         smooth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """V and ∂V/∂z at points located by :meth:`domain` (scaled coordinates)."""
        return self.nav.evaluate_located(cells, bary, want_grad, smooth)

    def control_from_gradient(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Scaled rates ``u = −R⁻¹Gᵀ g`` for scaled points and gradients ``(K, 3)``."""
        return self.nav.control_from_gradient(x, g)

    def compiled_tables(self) -> dict | None:
        """None: C-space steps are certified on the exact polygons (numpy steps)."""
        return None

    def descend(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Gradient-flow paths with exact certificates; see :func:`femnav.cspace.descend`."""
        from ._paths import descend

        return descend(self, x0, **kwargs)

    def simulate(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Closed-loop stochastic rollouts; see :func:`femnav.cspace.simulate`."""
        from ._paths import simulate

        return simulate(self, x0, **kwargs)

    def rollout(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Deprecated: :meth:`simulate`."""
        warn_deprecated("CSpaceField.rollout", "CSpaceField.simulate")
        return self.simulate(x0, **kwargs)
