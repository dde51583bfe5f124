"""Path domains: what the rollout kernel and the path integrator ask of a free space.

:class:`PathDomain` is the protocol (locate points, test a step for an exit,
classify exits). Each discretisation implements it in its own slice:
:class:`femnav.fem.RolloutDomain` on a mesh of a World, :class:`femnav.grid.GridDomain`
on an ImplicitWorld's grid, :class:`femnav.cspace.CSpaceDomain` on the exact SE(2)
configuration space. The rollout kernel and the path integrator run on any PathDomain.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


__all__ = ["PathDomain", "boundary_crossing", "apply_control_matrix", "CROSSING_BISECTIONS"]

#: bisections of a step that left the mesh (exit point to 2⁻¹⁴ of the step)
CROSSING_BISECTIONS = 14


@runtime_checkable
class PathDomain(Protocol):
    """The free space as the rollout kernel and the path integrator see it.

    Points are ``(K, d)`` float arrays in the domain's coordinates; a location is
    ``cells : (K,) int`` (−1: not in the free space) and ``bary : (K, d+1) float``
    in the mesh on which the field (and :meth:`noise_table`) lives.

    Attributes
    ----------
    h : float
        Mesh size (default steps).
    scale : float
        Domain size (default time limits).
    part_names : tuple of str
        Exit parts; exits are reported as indices into it.
    outcomes : tuple of str
        Outcome of an exit at each part (``"goal"``, ``"collision"``, ...).
    bridge : bool
        Whether :meth:`noise_table` holds boundary distances for the
        Brownian-bridge exit test (and :meth:`project` works).
    """

    # read-only properties, so that a frozen dataclass or a class with properties satisfies it
    @property
    def h(self) -> float: ...

    @property
    def scale(self) -> float: ...

    @property
    def part_names(self) -> tuple[str, ...]: ...

    @property
    def outcomes(self) -> tuple[str, ...]: ...

    @property
    def bridge(self) -> bool: ...

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Field coordinates of ``x : (K, d)`` (e.g. θ modulo 2π)."""

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cells, bary)`` of ``x : (K, d)``; cells −1 outside the free space."""

    def advance(self, a: np.ndarray, b: np.ndarray, cells: np.ndarray,
                warm: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
        """Locate the ends ``b`` of the steps ``a → b`` (``a`` in ``cells``);
        cells −1 where the step left the free space. Also returns the fraction
        of steps that stayed in their cell (``warm``: try ``cells`` first)."""

    def exits(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exit points ``(K, d)`` and parts ``(K,)`` of steps ``a → b`` that left."""

    def classify(self, x: np.ndarray) -> np.ndarray:
        """Part index ``(K,)`` of points ``x`` outside the free space."""

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest boundary points ``(K, d)`` and their parts ``(K,)`` (bridge exits)."""

    def noise_table(self, sigma: np.ndarray) -> np.ndarray:
        """Nodal ``(n, 4)``: distance to the boundary, to obstacles and walls, to
        goals, and ``nᵀΣn`` (NaN where unknown)."""

    def interpolate(self, table: np.ndarray, cells: np.ndarray,
                    bary: np.ndarray) -> np.ndarray:
        """Nodal ``table`` at located points → ``(K, columns)``."""

    def compiled_steps(self, problem: Any, field: Any, controlled: bool,
                       policy: Callable[..., Any] | None) -> Callable[..., Any] | None:
        """A compiled stepping loop for this case, or None (the kernel's numpy steps).

        The runner is called as ``run(rng, T, L, R, **options)`` with the kernel's
        arrays and returns the state of the paths still running (see
        :func:`femnav.fem.run_steps`)."""


class _Locator(Protocol):
    """What :func:`boundary_crossing` asks of a locator (a :class:`PathDomain` is one)."""

    def locate(self, x: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        """``(cells, bary)`` of ``x : (K, d)``; cells −1 outside."""


def boundary_crossing(locator: _Locator, a: NDArray[np.float64], b: NDArray[np.float64],
                      n: int = CROSSING_BISECTIONS) -> NDArray[np.float64]:
    """Points ``(k, d)`` on the segments ``a → b`` (a inside, b outside) at the mesh
    boundary, by ``n`` bisections."""
    lo, hi = a.copy(), b.copy()
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        ins = locator.locate(mid)[0] >= 0
        lo[ins], hi[~ins] = mid[ins], mid[~ins]
    ends: NDArray[np.float64] = 0.5 * (lo + hi)
    return ends


def apply_control_matrix(G: Any, x: NDArray[np.float64], u: NDArray[np.float64]
                         ) -> NDArray[np.float64]:
    """``G(x) u`` for ``u : (K, m)`` → ``(K, d)``; ``G = None`` is the identity."""
    if G is None:
        return u
    if callable(G):
        from ..errors import ProblemError

        try:
            Gx = np.asarray(G(x), dtype=float)
        except Exception as exc:  # a user callable: any exception is the user's
            raise ProblemError(f"G raised {type(exc).__name__}: {exc} (G maps x (N, d) to "
                               "(N, d, m))") from exc
        if Gx.ndim != 3 or Gx.shape[0] != len(x) or Gx.shape[2] != u.shape[1]:
            raise ProblemError(f"G returned shape {Gx.shape}; expected ({len(x)}, d, "
                               f"{u.shape[1]})")
        if not np.all(np.isfinite(Gx)):
            raise ProblemError("G returned non-finite values (NaN or inf)")
        Gxu: NDArray[np.float64] = np.einsum("ndm,nm->nd", Gx, u)
        return Gxu
    Gu: NDArray[np.float64] = u @ np.asarray(G).T
    return Gu
