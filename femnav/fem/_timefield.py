"""The field of a finite-horizon problem: V(x, t), ∇V(x, t), u*(x, t) and closed loops in time.

Between the stored time levels V is linear in t; in space each level is a P1
:class:`~femnav.fem.NavigationField` on the shared mesh (the same evaluation,
locator and caches). Rollouts move the parts with time, pay φ where they exit
(static or moving part) and φ_T at T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import count
from ..errors import ProblemError
from ..field import FieldMethods
from ..problem import NavigationProblem, state_cost_at, takes_time, terminal_values
from ._field import NavigationField

__all__ = ["TimeField", "TimeRollouts"]

_BISECT = 12  # bisection steps for the exit point of a step (2⁻¹² of the step)


@dataclass(frozen=True, eq=False)
class TimeRollouts:
    """Closed-loop paths of a :class:`TimeField` from one start.

    Attributes
    ----------
    cost : (P,) float
        Running cost plus the exit cost (φ of the part hit, or φ_T at T).
    outcome : (P,) str
        ``"goal"``, ``"collision"`` (an obstacle, static or moving, or the wall) or
        ``"timeout"`` (still free at T), as :class:`~femnav.paths.Rollouts`.
    part : (P,) str
        The part each path exited through (``""`` at the horizon).
    exit_time : (P,) float
    """

    cost: NDArray[np.float64]
    outcome: NDArray[np.str_]
    part: NDArray[np.str_]
    exit_time: NDArray[np.float64]

    @property
    def mean_cost(self) -> float:
        return float(self.cost.mean())

    @property
    def se(self) -> float:
        """Standard error of :attr:`mean_cost`."""
        return float(self.cost.std(ddof=1) / math.sqrt(len(self.cost))) if len(self.cost) > 1 else math.nan

    def rate(self, outcome: str) -> float:
        """Share of the paths with this outcome (``"goal"``, ``"collision"``, ``"timeout"``)."""
        return float(np.mean(self.outcome == outcome))

    def share(self, part: str) -> float:
        """Share of the paths that exited through ``part`` (a part's name)."""
        return float(np.mean(self.part == part))

    def __repr__(self) -> str:
        return (f"TimeRollouts({len(self.cost)} paths: cost {self.mean_cost:.4g} ± {self.se:.2g}, "
                f"goal {self.rate('goal'):.1%}, collision {self.rate('collision'):.1%}, "
                f"timeout {self.rate('timeout'):.1%})")


def _stationary(problem: NavigationProblem) -> NavigationProblem:
    """The problem without its horizon, for the per-level spatial evaluation."""
    q = problem.q if problem.q is not None and not takes_time(problem.q) else None
    return replace(problem, costs={k: v for k, v in problem.costs.items() if k not in problem.moving},
                   q=q, horizon=None, terminal_cost=None, moving={})


@dataclass(frozen=True, eq=False)
class TimeField(FieldMethods):
    """V(x, t) of a problem with a horizon (from :func:`femnav.solve` with ``dt=``).

    Attributes
    ----------
    problem : NavigationProblem
    wmesh : WorldMesh
    basis : skfem basis (P1)
    times : (L,) float
        0 = t₀ < … < t_{L−1} = T.
    levels : (L, n) float
        V at every node and level.
    info : dict
        ``scheme``, ``dt``, ``steps``, ``unknowns``, ``sweeps``, ``bytes`` (of the levels).
    base : NavigationField, optional
        The spatial field of level 0 (a loaded field's); default built from ``problem``.
    rings : (L, n) bool, optional
        :meth:`moving_ring` of every level (a loaded field's, whose moving parts
        are not stored); default computed from ``problem.moving``.
    """

    problem: NavigationProblem
    wmesh: Any
    basis: Any
    times: NDArray[np.float64]
    levels: NDArray[np.float64]
    info: dict = field(default_factory=dict)
    base: Any = field(default=None, repr=False)
    rings: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def horizon(self) -> float:
        return float(self.times[-1])

    @property
    def bounds(self) -> NDArray[np.float64]:
        """``(2, d)`` the bounding box of the mesh."""
        return self.level(0).bounds

    @property
    def lam(self) -> float:
        return float(self.problem.lam)

    def contains(self, x: ArrayLike) -> Any:
        """Whether points ``x : (N, d)`` lie in the meshed (static) free space."""
        return self.level(0).contains(x)

    @property
    def dim(self) -> int:
        return int(self.basis.doflocs.shape[0])

    def __repr__(self) -> str:
        moving = sorted(getattr(self.problem, "moving", None) or {})
        return (f"TimeField(T={self.horizon:g}, {len(self.times) - 1} steps of "
                f"{self.info.get('dt', float('nan')):g} ({self.info.get('scheme', '?')}), "
                f"{self.levels.shape[1]} nodes, moving={moving})")

    @property
    def base_field(self) -> NavigationField:
        """The spatial field of level 0 without the moving parts' blend (what each level's
        field is made from, :meth:`level`)."""
        self.level(0)
        return self._cache["base"]

    def level(self, k: int) -> NavigationField:
        """The spatial field of time level ``k`` (``times[k]``)."""
        fields = self._cache
        if "base" not in fields and self.base is not None:
            fields["base"] = self.base  # a loaded field's level 0 (its problem is stored)
        if "base" not in fields:
            fields["base"] = NavigationField(problem=_stationary(self.problem), wmesh=self.wmesh,
                                             basis=self.basis, V=self.levels[0],
                                             G=self.problem.G)
        if k not in fields:
            base = fields["base"]
            f = base.with_values(self.levels[k])
            if getattr(self.problem, "moving", None) or self.rings is not None:
                # next to the nodes a moving part covers at this level V jumps to the part's
                # cost within a cell, where log-space interpolation (exact only for the
                # layer a wall carries) gives unbounded gradients: V-linear there
                theta = np.array(base.vertex_blend, dtype=float)
                near = self.moving_ring(k)
                if near.any():
                    theta[near[:len(theta)]] = 1.0
                    f = replace(f, blend=theta)
            fields[k] = f
        return fields[k]

    def moving_ring(self, k: int) -> NDArray[np.bool_]:
        """``(n,)`` the nodes covered by a moving part at level ``k`` and their 1-ring
        (evaluated V-linear there: V jumps to the part's cost within a cell)."""
        from ..problem import covered_parts

        if self.rings is not None:
            return np.asarray(self.rings[k], bool)
        if not getattr(self.problem, "moving", None):
            return np.zeros(self.levels.shape[1], bool)
        x = self.basis.doflocs.T
        mask = covered_parts(self.problem, x, float(self.times[k]))[0]
        if not mask.any():
            return mask
        t = self.wmesh.mesh.t.T
        hit = mask[t].any(axis=1)
        ring = np.zeros(len(x), bool)
        ring[t[hit].ravel()] = True
        return ring

    def _bracket(self, t: float) -> tuple[int, float]:
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ProblemError(f"t={t!r} must be a number in [0, {self.horizon:g}]") from None
        if not (math.isfinite(t) and -1e-12 <= t <= self.horizon * (1 + 1e-12)):
            raise ProblemError(f"t={t!r} must be in [0, horizon={self.horizon:g}]")
        k = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        s = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return k, float(np.clip(s, 0.0, 1.0))

    def _mix(self, what: str, x: ArrayLike, t: float) -> Any:
        k, s = self._bracket(t)
        a = getattr(self.level(k), what)(x)
        if s == 0.0:
            return a
        b = getattr(self.level(k + 1), what)(x)
        return (1 - s) * np.asarray(a) + s * np.asarray(b)

    def value(self, x: ArrayLike, t: float = 0.0) -> Any:
        """V at ``x : (N, d)`` and time ``t`` → ``(N,)`` (a float for one point; NaN outside)."""
        return self._mix("value", x, t)

    def gradient(self, x: ArrayLike, t: float = 0.0) -> Any:
        """∇V at ``x : (N, d)`` and time ``t`` → ``(N, d)``."""
        return self._mix("gradient", x, t)

    def value_and_gradient(self, x: ArrayLike, t: float = 0.0) -> tuple[Any, Any]:
        """V ``(N,)`` and ∇V ``(N, d)`` at ``x : (N, d)`` and time ``t``."""
        return self.value(x, t), self.gradient(x, t)

    def control(self, x: ArrayLike, t: float = 0.0) -> Any:
        """u*(x, t) = −R⁻¹Gᵀ∇V(x, t) at ``x : (N, d)`` → ``(N, m)``."""
        return self._mix("control", x, t)

    def desirability(self, x: ArrayLike, t: float = 0.0) -> Any:
        """Ψ = exp(−V/λ) at ``x`` and ``t``."""
        return np.exp(-np.asarray(self.value(x, t)) / self.problem.lam)

    # -- paths ------------------------------------------------------------
    def _exits(self, x: NDArray[np.float64], t: float) -> tuple[NDArray[np.bool_], list[str]]:
        """Which points ``x : (K, d)`` have left the free space at time t, and through which part."""
        out = ~self.level(0).contains(x)
        part = [""] * len(x)
        names = self.problem.world.part_names
        if out.any():
            idx = self.problem.world.part_at(x[out])
            for j, i in zip(np.flatnonzero(out), idx):
                part[j] = names[i] if i >= 0 else "wall"
        for name, mv in (getattr(self.problem, "moving", None) or {}).items():
            hit = mv.contains(x, t) & ~out
            for j in np.flatnonzero(hit):
                part[j] = name
            out |= hit
        return out, part

    def _class(self, name: str) -> str:
        moving = getattr(self.problem, "moving", None) or {}
        if name in moving:
            return moving[name].kind
        return self.problem.world.part_class(name)

    def simulate(self, x0: ArrayLike, t0: float = 0.0, n_paths: int = 100, *,
                 dt: float | None = None, seed: int | None = 0, noise: bool = True,
                 control: bool = True) -> TimeRollouts:
        """Euler–Maruyama closed loops ``dx = (f + G u*(x, t)) dt + L dω`` (``LLᵀ = Σ``) from ``x0`` at ``t0``.

        Parameters
        ----------
        x0 : (d,) float
            In the free space at ``t0`` (not inside a moving part).
        t0 : float
        n_paths : int
        dt : float, optional
            Step; default ``h²/(4σ_max)`` as the stationary rollouts (h of the mesh),
            at most a quarter of the solve's Δt. The Euler–Maruyama bias next to
            costly walls is O(dt): a coarser step over-charges the walls.
        seed : int, optional
        noise : bool
            False: deterministic descent (one path suffices).
        control : bool
            False: the passive process (no control, no control cost) — the
            Feynman–Kac process of Ψ (see :meth:`feynman_kac`).

        Returns
        -------
        TimeRollouts
        """
        pr = self.problem
        n_paths = count("n_paths", n_paths)
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (self.basis.doflocs.shape[0],) or not np.all(np.isfinite(x0)):
            raise ProblemError(f"x0={x0.tolist()} must be a finite point of the world's dimension")
        k0, _ = self._bracket(t0)
        out, part = self._exits(x0[None], float(t0))
        if out[0]:
            raise ProblemError(f"x0={x0.tolist()} is not in the free space at t0={float(t0):g} "
                               f"(inside {part[0]!r})")
        if dt is None:  # as the stationary rollouts (h²/4σ_max), and at most a quarter solve step
            hd = float(self.level(0).domain().h)
            step = min(hd * hd / (4 * float(np.linalg.eigvalsh(pr.sigma)[-1])),
                       self.info.get("dt", self.horizon) / 4)
        else:
            step = float(dt)
        if not (math.isfinite(step) and step > 0):
            raise ProblemError(f"dt={dt!r} must be a number > 0")
        rng = np.random.default_rng(seed)
        w, U = np.linalg.eigh(pr.sigma)
        L = U * np.sqrt(np.clip(w, 0, None))
        R = np.atleast_2d(pr.control_cost)
        X = np.repeat(x0[None], n_paths, axis=0)
        cost = np.zeros(n_paths)
        alive = np.ones(n_paths, bool)
        part_out = np.full(n_paths, "", dtype=object)
        t_exit = np.full(n_paths, self.horizon)
        t = float(t0)
        G = pr.G
        while alive.any() and t < self.horizon - 1e-12:
            h = min(step, self.horizon - t)
            idx = np.flatnonzero(alive)
            xa = X[idx]
            drift = pr.drift_at(xa)
            rate = state_cost_at(pr, xa, t)
            if control:
                u = np.atleast_2d(self.control(xa, t))
                u = np.nan_to_num(u)
                Gu = u if G is None else (u @ np.asarray(G).T if not callable(G)
                                          else np.einsum("ndm,nm->nd", np.asarray(G(xa)), u))
                rate = rate + 0.5 * np.einsum("ni,ij,nj->n", u, R, u)
            else:
                Gu = 0.0
            move = (drift + Gu) * h
            if noise:
                move = move + math.sqrt(h) * rng.standard_normal(xa.shape) @ L.T
            new = xa + move
            gone, names = self._exits(new, t + h)
            frac = np.ones(len(idx))
            if gone.any():  # the share of the step before the exit, by bisection on the segment
                j = np.flatnonzero(gone)
                lo, hi = np.zeros(len(j)), np.ones(len(j))
                for _ in range(_BISECT):
                    mid = 0.5 * (lo + hi)
                    out = self._exits(xa[j] + mid[:, None] * move[j], t + h)[0]
                    hi = np.where(out, mid, hi)
                    lo = np.where(out, lo, mid)
                frac[j] = hi
            cost[idx] += rate * h * frac
            X[idx] = new
            for j in np.flatnonzero(gone):
                i = idx[j]
                alive[i] = False
                part_out[i] = names[j]
                t_exit[i] = t + frac[j] * h
                cost[i] += float(pr.boundary_cost(names[j], new[j:j + 1])[0])
            t += h
        if alive.any():
            cost[alive] += terminal_values(pr, X[alive])
        outcome = np.array(["timeout" if p == "" else "goal" if self._class(p) == "goal"
                            else "collision" for p in part_out])
        return TimeRollouts(cost=cost, outcome=outcome, part=part_out.astype(str), exit_time=t_exit)

    def descend(self, x0: ArrayLike, t0: float = 0.0, *, dt: float | None = None) -> TimeRollouts:
        """The noise-free closed loop from ``x0`` at ``t0`` (one path; see :meth:`simulate`)."""
        return self.simulate(x0, t0, 1, dt=dt, noise=False)

    def feynman_kac(self, x0: ArrayLike, t0: float = 0.0, n_paths: int = 2000, *,
                    dt: float | None = None, seed: int | None = 0) -> tuple[float, float]:
        """Monte Carlo Ψ(x0, t0) = E[exp(−(∫q dt + φ_exit)/λ)] over the passive process.

        Returns
        -------
        (psi, se) : float, float
            The estimate and its standard error (exits detected at the steps, so
            the estimate carries an O(√dt) bias).
        """
        r = self.simulate(x0, t0, n_paths, dt=dt, seed=seed, control=False)
        z = np.exp(-r.cost / self.problem.lam)
        return float(z.mean()), float(z.std(ddof=1) / math.sqrt(len(z)))
