"""Result types of the rollout kernel: :class:`Rollouts` (one type for every rollout
API, flat and C-space), :class:`FeynmanKac` and :class:`Certificate`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Rollouts", "FeynmanKac", "Certificate", "MIN_GOAL_PATHS",
           "MAX_TIMEOUT"]


@dataclass(frozen=True, eq=False, repr=False)
class Rollouts:
    """Closed-loop (or passive) stochastic rollouts; per-path arrays have length n.

    Statistics (:attr:`success`, :attr:`mean_cost`, ...) are per start ``(K,)``,
    or floats when the rollouts left from one ``(d,)`` start.

    Attributes
    ----------
    x0 : (K, d) float
        The starts; ``start : (n,) int`` says which one each path left from.
    outcome : (n,) str
        The exit part's outcome (``"goal"``, ``"collision"``; ``"wall"`` in a
        C-space) or ``"timeout"``.
    part : (n,) int
        Index into ``part_names`` of the part where the path exited, −1 on timeout.
    exit_time : (n,) float
        τ (NaN on timeout).
    running_cost, boundary_cost, cost : (n,) float
        ``∫(q + ½uᵀRu) dt`` (up to ``t_max`` on timeout), φ(X_τ) and their sum
        (NaN boundary/total on timeout).
    length : (n,) float
        Path length.
    min_clearance : (n,) float
        Smallest distance to an obstacle or the wall along the path (at the
        steps); NaN where the domain has no distance table (C-space).
    exit_point : (n, d) float
        X_τ: the bisected crossing of the last step (the exact contact in a
        C-space), or the nearest boundary point for a Brownian-bridge exit; NaN
        on timeout.
    paths : list of (k, d) float or None
        Recorded paths (``record``), in path order.
    """

    x0: NDArray[np.float64]
    start: NDArray[np.intp]
    outcome: NDArray[np.str_]
    part: NDArray[np.intp]
    part_names: tuple[str, ...]
    exit_time: NDArray[np.float64]
    running_cost: NDArray[np.float64]
    boundary_cost: NDArray[np.float64]
    length: NDArray[np.float64]
    min_clearance: NDArray[np.float64]
    exit_point: NDArray[np.float64]
    paths: list[NDArray[np.float64]] | None
    dt: float
    t_max: float
    controlled: bool
    single: bool

    @property
    def cost(self) -> NDArray[np.float64]:
        """Total cost ``(n,)``."""
        return self.running_cost + self.boundary_cost

    @property
    def part_name(self) -> NDArray[np.object_]:
        """Exit part names ``(n,)`` object (None on timeout)."""
        return np.array(tuple(self.part_names) + (None,), dtype=object)[self.part]

    def per_start(self, values: NDArray[Any], mask: NDArray[np.bool_] | None = None
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and standard error of ``values : (n,)`` (where ``mask``) per start: two ``(K,)``."""
        mask = np.ones(len(values), np.bool_) if mask is None else mask
        K = len(self.x0)
        s, v = self.start[mask], np.asarray(values, float)[mask]
        cnt = np.bincount(s, minlength=K)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.bincount(s, v, K) / cnt
            return mean, np.sqrt(np.bincount(s, (v - mean[s]) ** 2, K) / (cnt - 1) / cnt)

    def _mean(self, values: NDArray[np.float64], mask: NDArray[np.bool_] | None = None
              ) -> tuple[float, float] | tuple[NDArray[np.float64], NDArray[np.float64]]:
        mean, se = self.per_start(values, mask)
        return (float(mean[0]), float(se[0])) if self.single else (mean, se)

    def _fraction(self, name: str) -> float | NDArray[np.float64]:
        return self._mean((self.outcome == name).astype(float))[0]

    @property
    def success(self) -> float | NDArray[np.float64]:
        """Fraction of paths reaching a goal (a float, or ``(K,)`` per start)."""
        return self._fraction("goal")

    @property
    def collision(self) -> float | NDArray[np.float64]:
        """Fraction of paths hitting an obstacle (or the wall, outside a C-space)."""
        return self._fraction("collision")

    @property
    def timeout(self) -> float | NDArray[np.float64]:
        """Fraction of paths still running at ``t_max``."""
        return self._fraction("timeout")

    def fraction(self, outcome: str) -> float:
        """Fraction of all n paths with this ``outcome`` (pooled over the starts)."""
        return float(np.mean(self.outcome == outcome))

    @property
    def mean_cost(self) -> float | NDArray[np.float64]:
        """Mean total cost over the paths that exited (timeouts excluded)."""
        return self._mean(self.cost, self.outcome != "timeout")[0]

    @property
    def cost_stderr(self) -> float | NDArray[np.float64]:
        """Standard error of :attr:`mean_cost`."""
        return self._mean(self.cost, self.outcome != "timeout")[1]

    @property
    def mean_exit_time(self) -> float | NDArray[np.float64]:
        """Mean τ over the paths that exited."""
        return self._mean(self.exit_time, self.outcome != "timeout")[0]

    def __repr__(self) -> str:
        return (f"Rollouts(n={len(self.start)}, starts={len(self.x0)}, dt={self.dt:g}, "
                f"success={np.round(self.success, 4)}, collision={np.round(self.collision, 4)}, "
                f"timeout={np.round(self.timeout, 4)}, mean_cost={np.round(self.mean_cost, 4)} "
                f"± {np.round(self.cost_stderr, 4)})")


#: Fewer paths than this reaching a goal (per start) make a Feynman–Kac estimate
#: meaningless (:attr:`FeynmanKac.meaningful`) and a certificate inconclusive.
MIN_GOAL_PATHS = 10
#: A certificate with a larger fraction of closed-loop timeouts is inconclusive.
MAX_TIMEOUT = 0.05


class _PsiStderr(NamedTuple):
    psi: float | NDArray[np.float64]
    stderr: float | NDArray[np.float64]


class FeynmanKac(_PsiStderr):
    """Monte-Carlo estimate of Ψ (a float, or ``(K,)`` for K starts) and its standard error.

    Unpacks as ``psi, stderr``. Also carries ``n_goal`` (int, or ``(K,)`` int): paths
    that reached a goal, ``n_paths`` (paths per start) and ``meaningful`` (bool or
    ``(K,) bool``). With fewer than :data:`MIN_GOAL_PATHS` goal paths the estimate is
    made of wall/obstacle exits: its standard error may be tiny but says nothing about
    the goal's share of Ψ, which unseen goal paths would carry. The estimate is
    *meaningful* when at least :data:`MIN_GOAL_PATHS` paths reached a goal, or when
    that share is bounded below the error anyway: ``(n_goal + 3)/n · w_max ≤ 3 SE``
    (the rule-of-three bound on the goal's probability times the largest weight
    ``max(1, exp(−cost/λ))``).
    """

    n_goal: int | NDArray[np.intp] | None
    n_paths: int | None
    meaningful: bool | NDArray[np.bool_]

    def __new__(cls, psi: float | NDArray[np.float64], stderr: float | NDArray[np.float64],
                n_goal: int | NDArray[np.intp] | None = None, n_paths: int | None = None,
                meaningful: bool | NDArray[np.bool_] = True) -> FeynmanKac:
        self = super().__new__(cls, psi, stderr)
        self.n_goal, self.n_paths, self.meaningful = n_goal, n_paths, meaningful
        return self

    def __repr__(self) -> str:
        return f"FeynmanKac(psi={self.psi!r}, stderr={self.stderr!r}, n_goal={self.n_goal!r}, " \
               f"n_paths={self.n_paths!r}, meaningful={self.meaningful!r})"


@dataclass(frozen=True, eq=False)
class Certificate:
    """Closed-loop cost against V, Feynman–Kac Ψ against Ψ_h; arrays of length K.

    Attributes
    ----------
    x0 : (K, d) float
    value, mean_cost, cost_stderr : (K,) float
        V(x0); mean and standard error of the closed-loop total cost under u*.
    success, timeout : (K,) float
        Fractions of closed-loop paths reaching a goal / still running at t_max.
    psi, psi_mc, psi_stderr : (K,) float
        ``field.desirability(x0)``; the Feynman–Kac estimate from uncontrolled
        rollouts (timeouts count 0) and its standard error.
    n_paths : int
    dt : float
    goal_paths : (K,) int or None
        Closed-loop paths that reached a goal.
    psi_goal_paths : (K,) int or None
        Uncontrolled (Feynman–Kac) paths that reached a goal; None without Feynman–Kac.
    psi_meaningful : (K,) bool or None
        Whether the Feynman–Kac estimate means something (:class:`FeynmanKac`);
        None without Feynman–Kac.
    cost_lower, cost_lower_stderr : (K,) float or None
        Mean over all paths (and its standard error) of a lower bound of each
        path's cost: its cost when it exited, its running cost so far plus the
        smallest boundary cost seen (at most 0) when it timed out. Decides
        "fails" even when timeouts leave the mean cost unknown.
    """

    x0: NDArray[np.float64]
    value: NDArray[np.float64]
    mean_cost: NDArray[np.float64]
    cost_stderr: NDArray[np.float64]
    success: NDArray[np.float64]
    timeout: NDArray[np.float64]
    psi: NDArray[np.float64]
    psi_mc: NDArray[np.float64]
    psi_stderr: NDArray[np.float64]
    n_paths: int
    dt: float
    goal_paths: NDArray[np.intp] | None = None
    psi_goal_paths: NDArray[np.intp] | None = None
    psi_meaningful: NDArray[np.bool_] | None = None
    cost_lower: NDArray[np.float64] | None = None
    cost_lower_stderr: NDArray[np.float64] | None = None

    @property
    def gap(self) -> NDArray[np.float64]:
        """``mean_cost − V(x0)`` ``(K,)``."""
        return self.mean_cost - self.value

    def holds(self, tol: float = 0.0) -> NDArray[np.bool_]:
        """``(K,) bool``: ``|mean_cost − V| ≤ 3 SE + tol`` (tol: the discretisation error)."""
        return np.abs(self.gap) <= 3 * self.cost_stderr + tol

    def verdict(self, tol: float = 0.0) -> NDArray[np.object_]:
        """``(K,) str``: ``"holds"``, ``"fails"`` or ``"inconclusive: <why>"`` per start.

        Inconclusive when the mean cost is not a valid estimate of the closed-loop cost:
        fewer than :data:`MIN_GOAL_PATHS` paths exited, or more than
        :data:`MAX_TIMEOUT` of them were still running at ``t_max`` (their cost is
        unknown). Otherwise :meth:`holds` decides. Either way "fails" when the
        lower bound of the cost (:attr:`cost_lower`) exceeds V by more than
        3 SE + tol: timeouts cannot make a path cheaper than its cost so far.
        """
        ok = self.holds(tol)
        exited = np.rint((1 - np.asarray(self.timeout)) * self.n_paths).astype(int)
        above = np.zeros(len(self.x0), bool)
        if self.cost_lower is not None:
            lse = np.nan_to_num(np.asarray(self.cost_lower_stderr, float))
            above = np.asarray(self.cost_lower) - 3 * lse > self.value + tol
        out = []
        for k in range(len(self.x0)):
            if above[k]:
                out.append("fails")
            elif exited[k] < MIN_GOAL_PATHS:
                out.append(f"inconclusive: {exited[k]} of {self.n_paths} paths exited")
            elif self.timeout[k] > MAX_TIMEOUT:
                out.append(f"inconclusive: {self.timeout[k]:.1%} of the paths timed out "
                           "(raise t_max)")
            else:
                out.append("holds" if ok[k] else "fails")
        return np.array(out, dtype=object)

    def __str__(self) -> str:
        head = f"{'x0':>16} {'V(x0)':>8} {'E[cost]':>8} {'±SE':>7} {'succ.':>6} " \
               f"{'Ψ_h':>9} {'Ψ_FK':>9} {'±SE':>8}  verdict"
        fk = np.ones(len(self.x0), bool) if self.psi_meaningful is None else self.psi_meaningful
        return "\n".join([head] + [
            f"{str(np.round(x, 3).tolist()):>16} {v:8.4f} {m:8.4f} {s:7.4f} {p:6.3f} "
            f"{a:9.4g} {b:9.4g} {c:8.2g}  {w}{'' if f else ' (Ψ_FK: too few goal paths)'}"
            for x, v, m, s, p, a, b, c, w, f in zip(
                self.x0, self.value, self.mean_cost, self.cost_stderr, self.success, self.psi,
                self.psi_mc, self.psi_stderr, self.verdict(), fk)])
