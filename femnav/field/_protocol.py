"""The :class:`Field` protocol: what every navigation field answers, whatever its discretisation.

femnav has one kind of result per solve, a *field*, and every field answers the
same calls with the same signatures: a body-fitted P1/P2 field in 2D or 3D
(:class:`femnav.fem.NavigationField`), an n-D grid field
(:class:`femnav.grid.GridFieldND`) and a C-space field
(:class:`femnav.cspace.CSpaceField`). A C-space pose is a point with ``d = 3``:
``x = (x, y, θ)``.

Points cross the protocol as ``x : (N, d)`` float arrays; a single ``(d,)`` point
gives a scalar (or a ``(d,)`` / ``(m,)`` vector) back. Points outside the free
space give NaN (and ``contains`` False); they never raise.

Two parts:

* the user-facing part: :attr:`~Field.dim`, :attr:`~Field.lam`,
  :attr:`~Field.problem`, :meth:`~Field.value`, :meth:`~Field.gradient`,
  :meth:`~Field.value_and_gradient`, :meth:`~Field.desirability`,
  :meth:`~Field.control`, :meth:`~Field.contains`, :meth:`~Field.descend`,
  :meth:`~Field.simulate`, :meth:`~Field.save` and :meth:`~Field.to_grid`;
* the hooks the path layer (:mod:`femnav.paths`) calls instead of reading a
  field's private state: :meth:`~Field.domain`, :meth:`~Field.evaluate_located`,
  :meth:`~Field.control_from_gradient` and :meth:`~Field.compiled_tables`, with
  the control matrix :attr:`~Field.G` and cost :attr:`~Field.control_cost`.
  Located points are in the coordinates of the field's :meth:`~Field.domain`
  (for a C-space the scaled ``(x, y, ℓ_θ θ)``).

:class:`FieldMethods` gives a concrete field the calls that are the same for
every kind (Ψ from V, grid sampling, saving).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # the path layer is above this one: its types appear in annotations only
    from ..paths import PathDomain, Rollouts

__all__ = ["Field", "FieldMethods", "ProblemControls", "PROTOCOL_METHODS", "PROTOCOL_ATTRIBUTES"]

#: the methods of :class:`Field` (the protocol test compares their signatures on every field)
PROTOCOL_METHODS = ("value", "gradient", "value_and_gradient", "desirability", "control",
                    "contains", "descend", "simulate", "save", "to_grid", "domain",
                    "evaluate_located", "control_from_gradient", "compiled_tables")
#: the attributes of :class:`Field`
PROTOCOL_ATTRIBUTES = ("dim", "lam", "problem", "G", "control_cost", "bounds")


@runtime_checkable
class Field(Protocol):
    """A navigation field: V, ∇V, Ψ and u* anywhere, paths and rollouts, files.

    Attributes
    ----------
    dim : int
        d, the dimension of the points.
    lam : float
        λ of ``V = −λ log Ψ``.
    problem : NavigationProblem
        The problem solved (a stored one for a loaded field).
    G : None, (d, m) float or callable
        The control matrix of ``dx = (f + G u) dt + …`` (None: the identity).
    control_cost : (m, m) float
        R.
    bounds : (d, 2) float
        ``[(lo, hi), ...]``: the axis-aligned box of the field's domain (the
        default of :meth:`to_grid`).
    """

    @property
    def dim(self) -> int: ...

    @property
    def lam(self) -> float: ...

    @property
    def problem(self) -> Any: ...

    @property
    def G(self) -> Any: ...

    @property
    def control_cost(self) -> NDArray[np.float64]: ...

    @property
    def bounds(self) -> NDArray[np.float64]: ...

    # -- the user's calls ----------------------------------------------------
    def value(self, x: ArrayLike) -> Any:
        """V at ``x : (N, d)`` → ``(N,)`` (a float for one ``(d,)`` point; NaN outside)."""

    def gradient(self, x: ArrayLike, *, smooth: bool = True, scaled: bool = False) -> Any:
        """∇V at ``x : (N, d)`` → ``(N, d)``.

        ``smooth``: the recovered continuous gradient where the discretisation has
        one (P1), else the element gradient. ``scaled``: derivatives in the
        coordinates the PDE was solved in (a C-space's ``(x, y, ℓ_θ θ)``; the
        same as False on other fields)."""

    def value_and_gradient(self, x: ArrayLike, *, scaled: bool = False) -> tuple[Any, Any]:
        """V ``(N,)`` and ∇V ``(N, d)`` at ``x : (N, d)``, locating the points once."""

    def desirability(self, x: ArrayLike) -> Any:
        """Ψ = exp(−V/λ) at ``x : (N, d)`` → ``(N,)`` (NaN outside)."""

    def control(self, x: ArrayLike, *, scaled: bool = False) -> Any:
        """u* = −R⁻¹G(x)ᵀ∇V(x) at ``x : (N, d)`` → ``(N, m)`` (NaN rows outside)."""

    def contains(self, x: ArrayLike) -> Any:
        """Whether ``x : (N, d)`` is in the field's free space → ``(N,) bool``."""

    def descend(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Gradient-flow paths of V from ``x0 : (K, d)`` (see :func:`femnav.descend`)."""

    def simulate(self, x0: ArrayLike, **kwargs: Any) -> Rollouts:
        """Closed-loop stochastic rollouts from ``x0 : (K, d)`` (see :func:`femnav.simulate`)."""

    def save(self, path: str | Path) -> Path:
        """Write the field atomically (``.npz`` reads back with :func:`femnav.load_field`)."""

    def to_grid(self, resolution: float, bounds: ArrayLike | None = None) -> dict[str, Any]:
        """V, ∇V and u* at the cell centres of a regular grid (see :func:`sample_grid`)."""

    # -- the hooks of the path layer ------------------------------------------
    def domain(self) -> PathDomain:
        """The free space as the rollout kernel and the path integrator see it."""

    def evaluate_located(self, cells: NDArray[np.intp], bary: NDArray[np.float64],
                         want_grad: bool = True, smooth: bool = True
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """V ``(K,)`` and ∇V ``(K, d)`` (or None) at points located by :meth:`domain`
        (``cells : (K,) int`` all ≥ 0, ``bary : (K, c) float``), in its coordinates."""

    def control_from_gradient(self, x: NDArray[np.float64], g: NDArray[np.float64]
                              ) -> NDArray[np.float64]:
        """``u = −R⁻¹G(x)ᵀ g`` for ``x, g : (K, d)`` in the domain's coordinates → ``(K, m)``."""

    def compiled_tables(self) -> dict[str, Any] | None:
        """The arrays of a compiled evaluation for the rollout kernel, or None (the
        kernel then calls :meth:`evaluate_located`)."""


class FieldMethods:
    """The calls that are the same on every field: Ψ from V, grid samples, files.

    A concrete field inherits them and defines the rest of :class:`Field`.
    """

    __slots__ = ()

    def desirability(self, x: ArrayLike) -> Any:
        """Ψ = exp(−V/λ) at ``x : (N, d)`` → ``(N,)`` (a float for one point; NaN outside)."""
        return np.exp(-self.value(x) / self.lam)  # type: ignore[attr-defined]

    def to_grid(self, resolution: float, bounds: ArrayLike | None = None) -> dict[str, Any]:
        """V, ∇V and u* at the cell centres of a regular grid (NaN off the free space);
        see :func:`femnav.field.sample_grid` for the arrays."""
        from ._sample import sample_grid

        return sample_grid(cast(Field, self), resolution, bounds)  # a concrete field is one

    def save(self, path: str | Path) -> Path:
        """Write the field atomically; returns the path.

        ``.npz`` is femnav's own file, read back whole by :func:`femnav.load_field`;
        mesh fields also write ``.vtu`` / ``.vtk`` / ``.xdmf`` for ParaView (Ψ, V, ∇V),
        a C-space field as its extruded field (the tetrahedral mesh in scaled
        coordinates ``(x, y, ℓ_θ θ)``); a grid field writes ``.npz`` only (another
        ending is a :class:`~femnav.ProblemError`)."""
        from ..io import save_field  # the file layer is above the fields: imported on use

        return save_field(self, path)  # type: ignore[arg-type]  # a concrete field is a Field


class ProblemControls:
    """``lam``, ``G`` and ``control_cost`` read from ``self.problem`` (fields whose control
    matrix and cost are the problem's own: grids, C-spaces)."""

    __slots__ = ()

    @property
    def lam(self) -> float:
        """λ of ``V = −λ log Ψ`` (the problem's)."""
        return float(self.problem.lam)  # type: ignore[attr-defined]

    @property
    def G(self) -> Any:
        """The problem's control matrix (None: the identity)."""
        return self.problem.G  # type: ignore[attr-defined]

    @property
    def control_cost(self) -> np.ndarray:
        """R, the problem's control cost ``(m, m)``."""
        return np.asarray(self.problem.control_cost)  # type: ignore[attr-defined]
