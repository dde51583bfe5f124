"""Paths and closed-loop rollouts in a periodic configuration space.

:class:`CSpaceDomain` is the C-space :class:`~femnav.paths.PathDomain`: points
are scaled poses ``z = (x, y, ℓ_θ θ)`` with θ unwrapped (continuous); the field
is evaluated at θ modulo 2π; a step's exit test is exact on the polygons
(:meth:`~femnav.cspace.CSpace.segment_free` for contacts on the way,
:meth:`~femnav.cspace.CSpace.classify` at its end for the goal and the wall).
:func:`descend` and :func:`simulate` are the shared integrator and rollout
kernel of :mod:`femnav.paths` on this domain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .._simplex import interpolate_p1
from .._validate import count, finite, points
from ..errors import GeometryError, ProblemError
from ..paths import Descent, Rollouts, integrate
from ..paths import simulate as _simulate
from ._space import TWO_PI

if TYPE_CHECKING:
    from ._field import CSpaceField

__all__ = ["CSpaceDomain", "PosePath", "descend", "simulate"]


_K = np.arange(100) + 0.5  # 100 near-uniform directions (Fibonacci sphere)
_DIRS = np.column_stack([np.sqrt(1 - (1 - 2 * _K / 100) ** 2) * np.cos(np.pi * (1 + 5 ** 0.5) * _K),
                         np.sqrt(1 - (1 - 2 * _K / 100) ** 2) * np.sin(np.pi * (1 + 5 ** 0.5) * _K),
                         1 - 2 * _K / 100])


class CSpaceDomain:
    """The free C-space of a :class:`CSpaceField` as a :class:`~femnav.paths.PathDomain`.

    Locations are in the field's extruded mesh (``field.nav``); ``bridge`` is
    False (no boundary distances: exits are tested exactly at the steps).
    """

    bridge = False

    def __init__(self, field: CSpaceField):
        self.cs, self.nav = field.cspace, field.nav
        self.period = TWO_PI * self.cs.ell
        cm = field.mesh
        self.h = min(cm.h_xy / math.sqrt(2), self.cs.ell * cm.h_theta)  # smallest cell size
        self.scale = self.cs.scale
        self.part_names = tuple(self.cs.part_names)
        self.outcomes = tuple("goal" if self.cs.part_class(n) == "goal" else
                              "wall" if n == "wall" else "collision" for n in self.part_names)
        self._obstacle_parts = np.array([self.part_names.index(n) for n in self.cs.obstacles],
                                        int)

    def wrap(self, z: np.ndarray) -> np.ndarray:
        """``z : (K, 3)`` with θ taken modulo 2π (the field's coordinates)."""
        return np.column_stack([z[:, :2], np.mod(z[:, 2], self.period)])

    def poses(self, z: np.ndarray) -> np.ndarray:
        """Poses ``(K, 3)`` of scaled points (θ unwrapped)."""
        return self.cs.from_scaled(z)

    def locate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Location in the field's mesh; cells −1 where the pose is not free (exact)."""
        cells, bary = self.nav.locator.locate(self.wrap(z))
        ok = np.flatnonzero(cells >= 0)
        cells[ok[self.cs.classify(self.poses(z[ok])) >= 0]] = -1
        return cells, bary

    def advance(self, a: np.ndarray, b: np.ndarray, cells: np.ndarray | None = None,
                warm: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
        """Locate the step ends ``b``; cells −1 where the motion ``a → b`` touches an
        obstacle or ``b`` is in the goal or outside the wall (exact)."""
        pa, pb = self.poses(a), self.poses(b)
        free = self.cs.segment_free(pa, pb, start_free=True)[0]
        out = ~free
        out[free] = self.cs.classify(pb[free], collision_free=True) >= 0
        cells, bary = self.nav.locator.locate(self.wrap(b))
        cells[out] = -1
        return cells, bary, 0.0

    def exits(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The contact point and obstacle of a motion ``a → b`` that touches one, else
        ``b`` and its part (goal, wall)."""
        pa, pb = self.poses(a), self.poses(b)
        free, tau, _ = self.cs.segment_free(pa, pb, start_free=True)
        ex, part = b.copy(), np.full(len(a), -1)
        if free.any():
            part[free] = self.cs.classify(pb[free], collision_free=True)
        hit = np.flatnonzero(~free)
        if hit.size:
            contact = pa[hit] + tau[hit, None] * (pb - pa)[hit]
            gap = self.cs.clearance(contact, per_obstacle=True, collision_free=True)
            part[hit] = self._obstacle_parts[np.argmin(gap, axis=1)]
            ex[hit] = a[hit] + tau[hit, None] * (b - a)[hit]
        rest = part < 0  # left the field's mesh without an exact exit: the reference point
        if rest.any():
            part[rest] = self.cs.classify(pb[rest])
        return ex, part

    def compiled_steps(self, problem, field, controlled: bool, policy):
        """None: the kernel's numpy steps (see :meth:`femnav.paths.PathDomain.compiled_steps`)."""
        return None

    def classify(self, z: np.ndarray) -> np.ndarray:
        """Exact part of poses ``z`` (scaled), −1 where free."""
        return np.asarray(self.cs.classify(self.poses(z)), int)

    def project(self, z: np.ndarray):
        """Not available (no boundary distances)."""
        raise ProblemError("a C-space has no boundary distances: rollouts use bridge=False")

    def noise_table(self, sigma: np.ndarray) -> np.ndarray:
        """No distances in a C-space: NaN ``(n_vertices, 4)``."""
        return np.full((self.nav.mesh.nvertices, 4), np.nan)

    def interpolate(self, table: np.ndarray, cells: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Nodal ``table`` at located points → ``(K, columns)``."""
        return interpolate_p1(self.nav.cell_vertices, cells, bary, table)


@dataclass(frozen=True, eq=False)
class PosePath(Descent):
    """A gradient-flow path in a C-space: a :class:`~femnav.paths.Descent` in scaled
    coordinates (``path``, its ``length``, ``time``) with the ``poses (k, 3)`` (θ
    unwrapped) and the exact smallest ``min_clearance`` at its points. ``reason``
    is "goal", "collision", "wall", "stall" or "time"."""

    poses: np.ndarray | None = None
    min_clearance: float = math.nan


def descend(field: CSpaceField, poses, *, step: float | None = None, max_steps: int = 5000,
            flow: str = "gradient"):
    """Steepest descent on V from ``poses : (N, 3)`` with an exact collision certificate.

    :func:`femnav.paths.integrate` on the C-space domain: Heun steps of at most
    ``step`` (scaled arc length, default half the smallest cell size) along
    ``−∇V/|∇V|`` (recovered gradient) or along u* (``flow="control"``), each
    accepted only if it decreases V and certified collision-free on the exact
    polygons (:meth:`~femnav.cspace.CSpace.segment_free`). A step that does not
    decrease V halves; below step/256 the path falls back to the element gradient,
    then to the best of 100 probe directions, then stalls. A contact ends the
    path with ``reason="collision"``; it ends in "goal" (or "wall") when a pose
    is in the exact C-goal (outside the domain).

    Returns
    -------
    PosePath, or list of PosePath
    """
    if flow not in ("gradient", "control"):
        raise ProblemError(f"flow={flow!r} must be 'gradient' or 'control'")
    dom, nav, cs = CSpaceDomain(field), field.nav, field.cspace
    P0, single = points(poses, 3, "poses", GeometryError)
    s_max = dom.h / 2 if step is None else finite("step", step, 0, strict=True)
    Rinv = np.linalg.inv(field.problem.control_cost)

    def vflow(z, cells, bary, mode, s):
        V, g = nav.evaluate_located(cells, bary)
        el = np.flatnonzero(mode == 1)
        if el.size:
            g[el] = nav.evaluate_located(cells[el], bary[el], smooth=False)[1]
        d = -g if flow == "gradient" else -(g @ Rinv.T)
        pr = np.flatnonzero(mode == 2)  # probe: the best of 100 directions
        if pr.size:
            y = z[pr, None] + s[pr, None, None] * _DIRS[None]
            vals = nav.value(dom.wrap(y.reshape(-1, 3))).reshape(pr.size, -1)
            d[pr] = _DIRS[np.argmin(np.where(np.isfinite(vals), vals, np.inf), axis=1)]
        return V, d, ~(np.linalg.norm(d, axis=1) > 0)

    out = []
    for p in integrate(dom, vflow, cs.to_scaled(P0, wrap=False), step=s_max, t_max=np.inf,
                       max_steps=count("max_steps", max_steps), monotone=True, n_modes=3,
                       stall_steps=None, value=lambda z: nav.value(dom.wrap(z))):
        q = cs.from_scaled(p.path)
        out.append(PosePath(p.path, p.reason, p.part, p.length, p.time, q,
                            float(np.min(cs.clearance(q)))))
    return out[0] if single else out


def simulate(field: CSpaceField, poses, n_paths: int = 1, dt: float | None = None, seed=0,
             t_max: float | None = None, controlled: bool = True, policy=None, record=False, *,
             drift_step: float | None = None, max_steps: int | None = None,
             bridge: bool = False, wall_step: float | None = None,
             wall_noise: float | None = None) -> Rollouts:
    """Euler–Maruyama rollouts of ``dz = (f + u) dt + Σ^{1/2} dW`` in scaled coordinates.

    :func:`femnav.paths.simulate` on the C-space domain: each step is certified
    on the exact polygons (a contact is a collision, exit point the contact) and
    its end pose classified exactly (wall, goal). Exits are detected at the steps
    only (no Brownian bridge: an O(√dt) late-exit bias).

    Parameters
    ----------
    field : CSpaceField
    poses : (K, 3) or (3,) float
        Start poses; ``n_paths`` paths leave from each.
    n_paths : int
    dt, t_max : float, optional
        Default 1e-3 and 20.
    seed : int, SeedSequence or None
        Default 0 (reproducible); None: fresh entropy.
    controlled : bool
    policy : callable, optional
        ``policy(z : (N, 3)) -> (N, 3)`` rates in scaled coordinates (θ wrapped).
    record : bool or int
        Keep the paths (scaled, θ unwrapped): all, or the first ``record`` of each start.
    drift_step : float, optional
        Shorten steps so that ``|f + u| dt ≤ drift_step · h`` (default: never).
    max_steps : int, optional
    bridge, wall_step, wall_noise
        Accepted for the :class:`~femnav.field.Field` protocol's calls (as
        :func:`femnav.certify` makes them) and unused: a C-space has no boundary
        distances, so there is no bridge test and no step limit near walls.

    Returns
    -------
    Rollouts
        ``x0`` the poses; ``outcome`` "goal", "collision", "wall" or "timeout";
        ``min_clearance`` NaN (not tracked).
    """
    P0, single = points(poses, 3, "poses", GeometryError)
    r = _simulate(field.nav, field.cspace.to_scaled(P0, wrap=False), n_paths,
                  1e-3 if dt is None else dt, seed, 20.0 if t_max is None else t_max,
                  controlled, policy, record, bridge=False, drift_step=drift_step,
                  max_steps=max_steps, domain=CSpaceDomain(field))
    return replace(r, x0=P0, single=single)
