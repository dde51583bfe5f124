"""Navigation problems: the parameters of the linear desirability PDE.

With matched noise ``λ G R⁻¹ Gᵀ = Σ`` the desirability ``Ψ = exp(−V/λ)`` solves

    0 = −(q/λ) Ψ + f·∇Ψ + ½ Tr(Σ ∇²Ψ)  in Ω,    Ψ = exp(−φ/λ)  on ∂Ω,

whose weak form (for constant Σ) is

    ∫ ½ (Σ∇Ψ)·∇v − (f·∇Ψ) v + (q/λ) Ψ v dx = 0   for all v vanishing on ∂Ω.

Degenerate noise. Σ must be symmetric positive definite unless the problem is
made by :meth:`NavigationProblem.from_dynamics` (which sets it when Σ is
singular) or with ``degenerate=True``: then Σ may be positive *semi*-definite
(e.g. noise on the velocity of a double integrator only). Where the diffusion
does not act across the boundary (nᵀΣn = 0), the process cannot leave there
unless the drift carries it out (f·n ≥ 0), and a Dirichlet value there would
over-determine the problem. ``dirichlet="exit"`` imposes φ only at boundary
points where ``nᵀΣn > 0`` or ``f·n ≥ 0`` (n the outward normal of an adjacent
boundary facet; Fichera's condition); elsewhere the DOFs stay unknowns (the
natural condition of the upwinded scheme). A cost may also say so itself:
:data:`NO_CONDITION` (the whole part) or :class:`Condition` (φ imposed only
where a mask holds). Both are accepted only by degenerate problems, so a NaN
or a forgotten part never passes silently for a positive definite Σ.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import finite as _finite
from .._validate import MATCHED_NOISE_TOL, matched_noise_residual
from .._validate import psd as _psd
from .._validate import spd as _spd
from ..errors import FemnavWarning, ProblemError
from ._dynamics import problem_from_dynamics
from ._horizon import check_horizon
from ..geometry import CLASS_NAMES, World

if TYPE_CHECKING:  # the worlds of other layers, for annotations only
    from ..cspace import CSpace
    from ..geometry import ImplicitWorld, World3D

__all__ = ["NavigationProblem", "DEFAULT_COSTS", "NO_CONDITION", "Condition", "from_dynamics"]

DEFAULT_COSTS = {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}


class _NoCondition:
    """The type of :data:`NO_CONDITION` (a singleton)."""

    _instance = None

    def __new__(cls):
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self):
        return "NO_CONDITION"

    def __reduce__(self):
        return "NO_CONDITION"


NO_CONDITION = _NoCondition()
"""Cost of a boundary part on which no Dirichlet condition is imposed (degenerate
problems only): its DOFs stay unknowns, and a rollout exiting there has cost NaN."""


@dataclass(frozen=True, eq=False)
class Condition:
    """Exit cost of a boundary part, imposed as a Dirichlet value only where ``where`` holds.

    Parameters
    ----------
    value : float or callable
        The exit cost φ (a number or ``φ(x : (N, d)) -> (N,)``), defined on the
        whole part: rollouts that leave through the part pay it everywhere.
    where : callable
        ``where(x : (N, d)) -> (N,) bool``: True where φ is imposed on the PDE,
        False where the part has no condition (e.g. where the characteristic
        flow enters the domain). Accepted by degenerate problems only.
    """

    value: object
    where: Callable

    def __post_init__(self):
        if not callable(self.where):
            raise ProblemError(f"Condition.where must be a callable (N, d) -> (N,) bool, "
                               f"got {self.where!r}")
        if not callable(self.value):
            object.__setattr__(self, "value", _finite("Condition.value", self.value))


#: |cost| / lam above this makes cost sums of rollouts overflow to inf − inf
MAX_COST = 1e8

def check_field_values(name, values, shape):
    """Raise :class:`ProblemError` unless ``values`` is finite with ``shape``."""
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError):  # ragged
        raise ProblemError(f"{name} returned a ragged sequence; expected an array of "
                           f"shape {shape}") from None
    if arr.dtype.kind not in "iufb":
        raise ProblemError(f"{name} returned values of dtype {arr.dtype}; expected real "
                           "numbers")
    arr = arr.astype(float)
    if arr.shape != shape:
        raise ProblemError(f"{name} returned shape {arr.shape}; expected {shape} "
                           f"for {shape[0]} points")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{name} returned non-finite values (NaN or inf)")
    return arr


@dataclass(frozen=True, eq=False)
class NavigationProblem:
    """A navigation problem on a world: noise, temperature, costs and dynamics.

    Parameters
    ----------
    world : World, World3D, ImplicitWorld or CSpace
    sigma : float or (d, d) float
        The noise covariance rate Σ (a scalar s means Σ = s·I). Symmetric
        positive definite, or positive semi-definite when ``degenerate``.
    lam : float
        λ > 0 of the matched-noise condition ``λ G R⁻¹ Gᵀ = Σ``.
    alpha : float
        Constant state cost q = α ≥ 0 (screened Poisson). Exclusive with ``q``.
    q : callable, optional
        State cost ``q(x : (N, d)) -> (N,)`` ≥ 0.
    drift : callable, optional
        Passive dynamics ``f(x : (N, d)) -> (N, d)``.
    costs : dict of str to float
        Boundary cost φ by part name or class (``"goal"``, ``"obstacle"``,
        ``"wall"``); a part's own name wins over its class. Missing classes
        take :data:`DEFAULT_COSTS`. A value may also be a callable
        ``φ(x : (N, d)) -> (N,)`` for a boundary cost that varies along the part,
        and (degenerate problems only) :data:`NO_CONDITION` or a :class:`Condition`.
    R : (d, d) or (m, m) float, optional
        Control cost; by default ``R = λ Σ⁻¹`` (G = I, matched noise). Required
        with ``G``.
    G : (d, m) float or callable, optional
        Control matrix of ``dx = (f + G u) dt + ...`` (``x : (N, d) -> (N, d, m)``
        when callable); None is the identity. A constant G must satisfy
        ``λ G R⁻¹ Gᵀ = Σ`` (a relative mismatch above 1e-6 warns; :meth:`from_dynamics`
        rejects it, and checks a callable G at sample points). :func:`femnav.solve` hands it to the field, so
        ``field.control`` is ``u* = −R⁻¹Gᵀ∇V``.
    degenerate : bool
        Accept a singular Σ and partial boundary conditions (see the module notes).
    dirichlet : {"all", "exit"}
        Where φ is imposed: on every boundary DOF, or only where the process can
        exit (``nᵀΣn > 0`` or ``f·n ≥ 0``; identical to "all" for SPD Σ).
    horizon : float, optional
        T > 0: the finite-horizon problem (V(x, t) for 0 ≤ t ≤ T, see
        :mod:`femnav.problem._horizon`); None is the first-exit problem. With a
        horizon ``q`` may take ``(x, t)``.
    terminal_cost : float or callable, optional
        φ_T, the cost of not having exited by T (required with a horizon):
        a number or ``φ_T(x : (N, d)) -> (N,)``.
    moving : dict of str to Moving, optional
        Parts that move over the horizon (:func:`femnav.moving`); their costs
        are given in ``costs`` by name or by their kind.

    Raises
    ------
    ProblemError
        Naming the offending parameter and value.
    """

    world: World | World3D | ImplicitWorld | CSpace
    sigma: object = 1.0
    lam: float = 1.0
    alpha: float = 0.0
    q: Callable | None = None
    drift: Callable | None = None
    costs: Mapping = field(default_factory=dict)
    R: object = None
    G: object = None
    degenerate: bool = False
    dirichlet: str = "all"
    horizon: float | None = None
    terminal_cost: object = None
    moving: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if not (isinstance(self.world, World) or hasattr(self.world, "part_names")):
            raise ProblemError(f"world must be a femnav World, got {type(self.world).__name__}")
        d = self.dim
        if not isinstance(self.degenerate, (bool, np.bool_)):
            raise ProblemError(f"degenerate={self.degenerate!r} must be True or False")
        if self.dirichlet not in ("all", "exit"):
            raise ProblemError(f"dirichlet={self.dirichlet!r} must be 'all' or 'exit'")
        check = _psd if self.degenerate else _spd
        object.__setattr__(self, "sigma", check("sigma", self.sigma, d))
        object.__setattr__(self, "lam", _finite("lam", self.lam, 0.0, strict=True))
        object.__setattr__(self, "alpha", _finite("alpha", self.alpha, 0.0))
        if self.q is not None:
            if not callable(self.q):
                raise ProblemError(f"q must be a callable (N, d) -> (N,), got {self.q!r}")
            if self.alpha != 0.0:
                raise ProblemError("give either a constant alpha or a callable q, not both")
        if self.drift is not None and not callable(self.drift):
            raise ProblemError(f"drift must be a callable (N, d) -> (N, d), got {self.drift!r}")
        if not isinstance(self.costs, Mapping):
            raise ProblemError(f"costs must be a mapping name -> cost, got {self.costs!r}")
        if not isinstance(self.moving, Mapping):
            raise ProblemError(f"moving must be a mapping name -> femnav.moving(...), got {self.moving!r}")
        T, phiT, mov = check_horizon(self)
        object.__setattr__(self, "horizon", T)
        object.__setattr__(self, "terminal_cost", phiT)
        object.__setattr__(self, "moving", mov)
        parts = set(self.world.part_names) | set(mov)
        costs = {}
        suggested = getattr(self.world, "costs", None)  # a map world's unknown-space cost
        given = {**(dict(suggested) if isinstance(suggested, Mapping) else {}), **self.costs}
        for k, v in given.items():
            if k not in parts and k not in CLASS_NAMES:
                raise ProblemError(
                    f"costs names {k!r}, which is no part of the world; accepted: "
                    f"{sorted(parts | set(CLASS_NAMES))}")
            if v is NO_CONDITION or isinstance(v, Condition):
                if not self.degenerate:
                    raise ProblemError(
                        f"costs[{k!r}]={v!r} leaves part of the boundary without a condition; "
                        "with a positive definite sigma the diffusion exits everywhere, so "
                        "every boundary point needs a cost (degenerate=True problems only)")
                costs[k] = v
            else:
                costs[k] = v if callable(v) else _finite(f"costs[{k!r}]", v)
                if not callable(v) and abs(costs[k]) > MAX_COST * self.lam:
                    raise ProblemError(f"costs[{k!r}]={v!r} is too large: "
                                       f"|cost| must be <= {MAX_COST:g}·lam "
                                       f"(lam={self.lam:g})")
        object.__setattr__(self, "costs", costs)
        if self.G is not None:
            self._check_control_matrix(d)
        elif self.R is not None:
            object.__setattr__(self, "R", _spd("R", self.R, d))

    def _check_control_matrix(self, d):
        if self.R is None:
            raise ProblemError("R: give the (m, m) control cost with a control matrix G")
        if callable(self.G):
            R = np.asarray(self.R, dtype=float)
            object.__setattr__(self, "R", _spd("R", R, 1 if R.ndim == 0 else len(R)))
            return
        G = np.asarray(self.G, dtype=float)
        if G.ndim != 2 or G.shape[0] != d or not np.all(np.isfinite(G)):
            raise ProblemError(f"G must be a finite ({d}, m) matrix or a callable "
                               f"(N, {d}) -> (N, {d}, m), got {np.shape(self.G)}")
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "R", _spd("R", self.R, G.shape[1]))
        mis = matched_noise_residual(G, self.R, self.lam, self.sigma)
        if mis > MATCHED_NOISE_TOL:
            S = self.lam * G @ np.linalg.solve(self.R, G.T)  # for the message
            warnings.warn(f"G, R: λ G R⁻¹ Gᵀ = {S.tolist()} differs from sigma = "
                          f"{self.sigma.tolist()} (relative mismatch {mis:.3g} > {MATCHED_NOISE_TOL:g}): V is "
                          "not the value of this control problem (matched noise broken)",
                          FemnavWarning, stacklevel=3)

    @classmethod
    def from_dynamics(cls, world: World | World3D | ImplicitWorld | CSpace,
                      f: Callable[..., Any] | None = None,
                      G: ArrayLike | Callable[..., Any] | None = None,
                      B: ArrayLike | Callable[..., Any] | None = None,
                      noise_cov: ArrayLike = 1.0, R: ArrayLike = 1.0,
                      q: float | Callable[..., Any] | None = None,
                      costs: Mapping[str, Any] | None = None, tol: float = MATCHED_NOISE_TOL,
                      **kwargs: Any) -> NavigationProblem:
        """The problem of ``dx = (f + G u) dt + B L dω``; see :func:`femnav.from_dynamics`."""
        return problem_from_dynamics(cls, world, f, G, B, noise_cov, R, q=q, costs=costs,
                                     tol=tol, **kwargs)

    def with_costs(self, costs: Mapping[str, Any] | None = None, **changes: Any
                   ) -> NavigationProblem:
        """A copy with some boundary costs changed (the others kept), and optionally
        other fields (``lam=``, ``alpha=``, …), validated like a new problem.

        Parameters
        ----------
        costs : dict of str to float or callable, optional
            Costs by part name or class (``"goal"``, ``"obstacle"``, ``"wall"``) that
            replace or add to :attr:`costs`.
        **changes
            Other fields of the problem.

        Returns
        -------
        NavigationProblem

        Examples
        --------
        >>> import femnav as fn
        >>> w = fn.World(fn.box((0, 0), (2, 1)), goals={"dock": fn.disc((1.7, 0.5), 0.2)})
        >>> p = fn.NavigationProblem(w, costs={"wall": 10.0})
        >>> p.with_costs({"dock": 1.5}).costs == {"wall": 10.0, "dock": 1.5}
        True
        """
        from dataclasses import fields, replace

        if costs is not None and not isinstance(costs, Mapping):
            raise ProblemError(f"costs must be a mapping name -> cost, got {costs!r}")
        known = {f.name for f in fields(self)}
        bad = sorted(set(changes) - known)
        if bad:
            raise ProblemError(f"with_costs: {bad} are no fields of NavigationProblem; "
                               f"accepted: {sorted(known)}")
        return replace(self, costs={**dict(self.costs), **dict(costs or {})}, **changes)

    @property
    def singular(self) -> bool:
        """Whether Σ is singular (rank-deficient noise)."""
        ev = np.linalg.eigvalsh(self.sigma)
        return bool(ev[0] <= 1e-12 * ev[-1])

    @property
    def dim(self) -> int:
        """Space dimension d (2 for planar worlds, 3 for solids)."""
        return int(getattr(self.world, "dim", 2))

    @property
    def control_cost(self) -> np.ndarray:
        """R, given or ``λ Σ⁻¹`` from the matched-noise condition with G = I."""
        if self.R is not None:
            return self.R
        if self.singular:
            raise ProblemError("R: sigma is singular, so there is no default R = λ Σ⁻¹; "
                               "give G and R (e.g. through NavigationProblem.from_dynamics)")
        return self.lam * np.linalg.inv(self.sigma)

    @property
    def level(self) -> str:
        """``"laplace"``, ``"screened"`` or ``"hjb"`` (the paper's three PDEs)."""
        if self.drift is not None or self.q is not None:
            return "hjb"
        return "screened" if self.alpha > 0 else "laplace"

    def cost_of(self, part: str) -> float | Callable[..., Any] | Condition | _NoCondition:
        """Boundary cost φ of a part (a float or a callable): its own entry, else its
        class', else the default."""
        if part in self.costs:
            return self.costs[part]
        if part in self.moving:
            return self.costs.get(self.moving[part].kind, DEFAULT_COSTS[self.moving[part].kind])
        cls = self.world.part_class(part) if part in self.world.part_names else (
            "goal" if part.startswith("goal") else "wall" if part == "wall" else "obstacle")
        return self.costs.get(cls, DEFAULT_COSTS[cls])

    def state_cost(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """q at points ``x : (N, d)`` → ``(N,)``, checked finite and ≥ 0."""
        if self.q is None:
            return np.full(len(x), self.alpha)
        try:
            out = self.q(x)
        except Exception as exc:
            raise ProblemError(f"q raised {type(exc).__name__}: {exc}") from exc
        out = check_field_values("q", np.broadcast_to(out, (len(x),)) if np.ndim(out) == 0
                                 else out, (len(x),))
        if np.any(out < 0):
            raise ProblemError(f"q returned negative values (min {out.min():g}); q must be >= 0")
        return out

    def drift_at(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """f at points ``x : (N, d)`` → ``(N, d)``, checked finite."""
        if self.drift is None:
            return np.zeros_like(x)
        try:
            out = self.drift(x)
        except Exception as exc:
            raise ProblemError(f"drift raised {type(exc).__name__}: {exc}") from exc
        return check_field_values("drift", out, x.shape)

    def boundary_cost(self, part: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """φ of ``part`` at points ``x : (N, d)`` → ``(N,)``, checked finite.

        The exit cost: a :class:`Condition`'s value everywhere on the part (its
        mask only limits where it is imposed); NaN on a :data:`NO_CONDITION` part.
        """
        c = self.cost_of(part)
        if c is NO_CONDITION:
            return np.full(len(x), np.nan)
        if isinstance(c, Condition):
            c = c.value
        if not callable(c):
            return np.full(len(x), c)
        try:
            out = c(x)
        except Exception as exc:
            raise ProblemError(f"costs[{part!r}] raised {type(exc).__name__}: {exc}") from exc
        return check_field_values(f"costs[{part!r}]", out, (len(x),))

    def dirichlet_cost(self, part: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """φ of ``part`` where it is imposed as a Dirichlet value, NaN where it is not.

        Parameters
        ----------
        part : str
        x : (N, d) float

        Returns
        -------
        (N,) float
            :meth:`boundary_cost`, with NaN where a :class:`Condition`'s mask is
            False and on a :data:`NO_CONDITION` part.
        """
        c = self.cost_of(part)
        out = self.boundary_cost(part, x)
        if isinstance(c, Condition):
            try:
                mask = np.asarray(c.where(x))
            except Exception as exc:
                raise ProblemError(f"costs[{part!r}].where raised {type(exc).__name__}: "
                                   f"{exc}") from exc
            if mask.shape != (len(x),) or mask.dtype != bool:
                raise ProblemError(f"costs[{part!r}].where returned {mask.dtype} of shape "
                                   f"{mask.shape}; expected a ({len(x)},) bool array")
            out = np.where(mask, out, np.nan)
        return out


#: :meth:`NavigationProblem.from_dynamics` as a function
from_dynamics = NavigationProblem.from_dynamics
NavigationProblem.from_dynamics.__func__.__doc__ = problem_from_dynamics.__doc__
