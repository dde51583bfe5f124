"""The calls every finite-horizon field shares: V(x, t) between time levels, and closed loops in time.

A time field (the mesh route's :class:`~femnav.fem.TimeField`, the grid route's
:class:`~femnav.grid.GridTimeField`) stores V at time levels ``times`` and gives
each level as a spatial field (``level(k)``, all levels on one mesh or grid).
:class:`TimeFieldMethods` makes V linear in t between levels and runs the
closed loops: rollouts move the parts with time, pay φ where they exit (a static
or moving part, the exit point bisected on the step) and φ_T at T.

A subclass provides ``problem``, ``times``, ``info``, ``level(k)``,
``_exits(x, t) -> (out (K,) bool, part names)``, ``_class(name)`` and ``_space_h()``
(the spacing that sets the default rollout step). Each step locates the paths
once: ``_locate(x)`` and ``_eval_located(k, loc)`` (defaults: the level's own
queries) let a subclass share one location between the levels and the exit test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import count, points, seed_sequence
from ..errors import ProblemError
from ..problem import state_cost_at, terminal_values
from ._domain import apply_control_matrix
from ._results import Certificate

__all__ = ["TimeRollouts", "TimeFieldMethods", "mark_hits", "mark_moving", "EXIT_BISECTIONS", "DRIFT_STEP", "LAYER_STEP", "MAX_SUBSTEPS"]

EXIT_BISECTIONS = 12  # bisection steps for the exit point of a step (2⁻¹² of the step)
DRIFT_STEP = 0.5  # a substep moves a path by at most this many cells (as the stationary rollouts)
LAYER_STEP = 0.05  # and |v| · substep ≤ this × σ/|v|, the length over which the drift v
# beats the noise: in a wall's layer |u*| ≈ σ/d, so a substep then moves 5 % of the distance d
MAX_SUBSTEPS = 64  # and a step has at most this many substeps


@dataclass(frozen=True, eq=False)
class TimeRollouts:
    """Closed-loop paths of a time field from one start.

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


def mark_hits(hit: NDArray[np.bool_], name: str, out: NDArray[np.bool_], part: list[str]) -> None:
    """The points ``hit`` not yet ``out`` leave through ``name``: ``out`` and ``part`` in place."""
    hit = hit & ~out
    for j in np.flatnonzero(hit):
        part[j] = name
    out |= hit


def mark_moving(problem: Any, x: NDArray[np.float64], t: float, out: NDArray[np.bool_],
                part: list[str]) -> None:
    """:func:`mark_hits` for every moving part of ``problem`` at time ``t``."""
    for name, mv in (getattr(problem, "moving", None) or {}).items():
        mark_hits(mv.contains(x, t), name, out, part)


def _int_seed(seq: np.random.SeedSequence) -> int:
    """A seed for :meth:`TimeFieldMethods.simulate` (which takes an int) from a spawned stream."""
    return int(seq.generate_state(1, np.uint64)[0] >> np.uint64(1))


class TimeFieldMethods:
    """V(x, t), ∇V, u*, Ψ and the closed loops of a time field (see the module notes)."""

    problem: Any
    times: NDArray[np.float64]
    info: dict[str, Any]

    def level(self, k: int) -> Any:  # pragma: no cover - every subclass has one
        raise NotImplementedError

    def _exits(self, x: NDArray[np.float64], t: float, loc: Any = None
               ) -> tuple[NDArray[np.bool_], list[str]]:  # pragma: no cover
        raise NotImplementedError

    def _class(self, name: str) -> str:
        """The class of part ``name`` ("goal", "obstacle", "wall"): a moving part's kind,
        else the world's."""
        moving = getattr(self.problem, "moving", None) or {}
        if name in moving:
            return str(moving[name].kind)
        return str(self.problem.world.part_class(name))

    def _space_h(self) -> float:  # pragma: no cover
        raise NotImplementedError

    @property
    def dim(self) -> int:  # pragma: no cover
        raise NotImplementedError

    def _locate(self, x: NDArray[np.float64]) -> Any:
        """A location of ``x : (K, d)`` that :meth:`_eval_located` and :meth:`_exits` take
        (default: the points themselves)."""
        return x

    def _eval_located(self, k: int, loc: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """V ``(K,)`` and ∇V ``(K, d)`` of level ``k`` at located points."""
        v, g = self.level(k).value_and_gradient(loc)
        return np.atleast_1d(v), np.atleast_2d(g)

    @property
    def horizon(self) -> float:
        return float(self.times[-1])

    @property
    def lam(self) -> float:
        return float(self.problem.lam)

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

    def _grad_bracket(self, t: float) -> tuple[int, float]:
        """:meth:`_bracket` for ∇V and u*: in the last step, level L−1 alone. The level at
        T is the terminal data, not a solve: where φ_T jumps against a goal's or a wall's
        cost it carries ∇V ≈ λ e^{Δφ/λ}/h (10⁵ next to ex16's dock), which the closed
        loop paid as ½|u|² in the last step (costs 200–870 against V = 5.2)."""
        k, s = self._bracket(t)
        return (k, 0.0) if k + 2 == len(self.times) else (k, s)

    def _mix(self, what: str, x: ArrayLike, t: float) -> Any:
        k, s = self._bracket(t) if what == "value" else self._grad_bracket(t)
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

    def _control_located(self, loc: Any, x: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """u*(x, t) ``(K, m)`` at located points: ∇V linear in t between the two levels
        (level L−1 alone in the last step, see :meth:`_grad_bracket`)."""
        k, s = self._grad_bracket(t)
        g = self._eval_located(k, loc)[1]
        if s > 0.0:
            g = (1 - s) * g + s * self._eval_located(k + 1, loc)[1]
        pr = self.problem
        G = pr.G
        if callable(G):
            Gx = np.asarray(G(x), float)
            GT_g = np.einsum("ndm,nd->nm", Gx, g)
        else:
            GT_g = g if G is None else g @ np.asarray(G)
        u: NDArray[np.float64] = -np.linalg.solve(np.atleast_2d(pr.control_cost), GT_g.T).T
        return u

    def _rollout_step(self, dt: float | None) -> float:
        """The rollouts' step: ``dt``, or as the stationary rollouts (h²/4σ_max) and at
        most a quarter of the solve's step."""
        if dt is None:
            hd = self._space_h()
            step = min(hd * hd / (4 * float(np.linalg.eigvalsh(self.problem.sigma)[-1])),
                       self.info.get("dt", self.horizon) / 4)
        else:
            step = float(dt)
        if not (math.isfinite(step) and step > 0):
            raise ProblemError(f"dt={dt!r} must be a number > 0")
        return step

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
            Step; default ``h²/(4σ_max)`` as the stationary rollouts (h of the mesh
            or grid), at most a quarter of the solve's Δt. The Euler–Maruyama bias
            next to costly walls is O(dt): a coarser step over-charges the walls.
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
        if x0.shape != (self.dim,) or not np.all(np.isfinite(x0)):
            raise ProblemError(f"x0={x0.tolist()} must be a finite point of the world's "
                               f"dimension {self.dim}")
        self._bracket(t0)
        out, part = self._exits(x0[None], float(t0))
        if out[0]:
            raise ProblemError(f"x0={x0.tolist()} is not in the free space at t0={float(t0):g} "
                               f"(inside {part[0]!r})")
        step = self._rollout_step(dt)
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
        hcell = self._space_h()
        smax = float(np.linalg.eigvalsh(pr.sigma)[-1])
        locs = self._locate(X)  # located once per substep (its ends), for the levels and exits
        while alive.any() and t < self.horizon - 1e-12:
            h = min(step, self.horizon - t)
            idx = np.flatnonzero(alive)
            rem = np.full(len(idx), h)  # what is left of this step, per path
            act = np.arange(len(idx))
            la = self._take(locs, idx)
            while act.size:  # substeps: |f + G u| · substep ≤ DRIFT_STEP · h (the wall layer)
                xa = X[idx[act]]
                drift = pr.drift_at(xa)
                rate = state_cost_at(pr, xa, t)
                if control:
                    u = np.nan_to_num(self._control_located(la, xa, t))
                    vel = drift + apply_control_matrix(pr.G, xa, u)
                    rate = rate + 0.5 * np.einsum("ni,ij,nj->n", u, R, u)
                else:
                    vel = drift
                with np.errstate(divide="ignore"):
                    v2 = np.einsum("nd,nd->n", vel, vel)
                    lim = np.minimum(DRIFT_STEP * hcell / np.sqrt(v2), LAYER_STEP * smax / v2)
                sub = np.clip(lim, h / MAX_SUBSTEPS, rem[act])
                move = vel * sub[:, None]
                if noise:
                    move = move + np.sqrt(sub)[:, None] * (rng.standard_normal(xa.shape) @ L.T)
                new = xa + move
                la = self._locate(new)
                gone, names = self._exits(new, t + h, la)
                frac = np.ones(len(act))
                if gone.any():  # the share of the substep before the exit, by bisection
                    j = np.flatnonzero(gone)
                    lo, hi = np.zeros(len(j)), np.ones(len(j))
                    for _ in range(EXIT_BISECTIONS):
                        mid = 0.5 * (lo + hi)
                        out = self._exits(xa[j] + mid[:, None] * move[j], t + h)[0]
                        hi = np.where(out, mid, hi)
                        lo = np.where(out, lo, mid)
                    frac[j] = hi
                pi = idx[act]
                cost[pi] += rate * sub * frac
                X[pi] = new
                for jj in np.flatnonzero(gone):
                    p_i = int(pi[jj])
                    alive[p_i] = False
                    part_out[p_i] = names[jj]
                    t_exit[p_i] = t + (h - rem[act[jj]]) + frac[jj] * sub[jj]
                    cost[p_i] += float(pr.boundary_cost(names[jj], new[jj:jj + 1])[0])
                rem[act] -= sub
                self._put(locs, pi, la)
                more = ~gone & (rem[act] > 1e-12 * h)
                act, la = act[more], self._take(la, more)
            t += h
        if alive.any():
            cost[alive] += terminal_values(pr, X[alive])
        outcome = np.array(["timeout" if p == "" else "goal" if self._class(p) == "goal"
                            else "collision" for p in part_out])
        return TimeRollouts(cost=cost, outcome=outcome, part=part_out.astype(str), exit_time=t_exit)

    @staticmethod
    def _take(loc: Any, rows: NDArray[Any]) -> Any:
        """The rows ``rows`` (a mask or indices) of a location (an array or a tuple of arrays)."""
        if isinstance(loc, tuple):
            return tuple(a[rows] for a in loc)
        return loc[rows]

    @staticmethod
    def _put(store: Any, rows: NDArray[np.intp], loc: Any) -> None:
        """Write a location of the paths ``rows`` into the location of all paths ``store``."""
        for a, b in zip(store, loc) if isinstance(store, tuple) else ((store, loc),):
            a[rows] = b

    def descend(self, x0: ArrayLike, t0: float = 0.0, *, dt: float | None = None) -> TimeRollouts:
        """The noise-free closed loop from ``x0`` at ``t0`` (one path; see :meth:`simulate`)."""
        return self.simulate(x0, t0, 1, dt=dt, noise=False)

    def certify(self, x0: ArrayLike, t0: float = 0.0, n_paths: int = 2000, *,
                dt: float | None = None, seed: int | np.random.SeedSequence | None = 0,
                feynman_kac: bool = True) -> Certificate:
        """The optimality certificate of V(·, t0): closed-loop cost against V(x0, t0).

        Every path ends by T (at an exit or with φ_T at the horizon), so its cost is
        always known: no timeouts, and :meth:`~femnav.paths.Certificate.verdict` is
        "holds" or "fails" (pass ``tol = |V_h − V_2h|`` for the discretisation).

        Parameters
        ----------
        x0 : (K, d) or (d,) float
            Starts, free at ``t0``.
        t0 : float
        n_paths : int
            Paths per start (closed loop, and again passive for Feynman–Kac).
        dt : float, optional
            The rollouts' step (see :meth:`simulate`).
        seed : int, SeedSequence or None
            Spawns independent streams per start: closed loop and passive.
        feynman_kac : bool
            Also estimate Ψ(x0, t0) from the passive process (NaN when False).

        Returns
        -------
        Certificate
            ``timeout`` is 0: a path still free at T has its cost (φ_T included), so the
            mean cost is always a valid estimate.
        """
        X0 = points(x0, self.dim, "x0", ProblemError)[0]
        if not np.isfinite(X0).all():
            raise ProblemError("x0: the starts must be finite")
        n_paths = count("n_paths", n_paths)
        streams = seed_sequence(seed).spawn(2 * len(X0))
        rows: list[tuple[float, ...]] = []
        goals = []
        for k, x in enumerate(X0):
            r = self.simulate(x, t0, n_paths, dt=dt, seed=_int_seed(streams[2 * k]))
            pm = ps = math.nan
            if feynman_kac:
                pm, ps = self.feynman_kac(x, t0, n_paths, dt=dt, seed=_int_seed(streams[2 * k + 1]))
            goals.append(int(np.sum(r.outcome == "goal")))
            rows.append((r.mean_cost, r.se, r.rate("goal"), pm, ps))
        a = np.array(rows, float).reshape(len(X0), 5)
        step = self._rollout_step(dt)
        return Certificate(X0, np.atleast_1d(np.asarray(self.value(X0, t0), float)), a[:, 0], a[:, 1],
                           a[:, 2], np.zeros(len(X0)),
                           np.atleast_1d(np.asarray(self.desirability(X0, t0), float)), a[:, 3],
                           a[:, 4], n_paths, float(step), np.array(goals, np.intp),
                           cost_lower=a[:, 0], cost_lower_stderr=a[:, 1])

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
