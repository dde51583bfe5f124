"""The options of every solve, as one validated value: :class:`SolverOptions`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal

from .._validate import count, finite
from ..errors import ProblemError

__all__ = ["SolverOptions", "SOLVER_OPTION_NAMES", "options_from"]

SOLVERS = ("auto", "direct", "amg")
AMGS = ("auto", "air", "rs", "sa")
MONOTONE = ("auto", True, False)


@dataclass(frozen=True)
class SolverOptions:
    """How a navigation problem's linear systems are solved: one value for every solve.

    The same defaults hold for meshes, grids, C-spaces and superposition bases;
    values are checked once, when the options are made (a :class:`~femnav.ProblemError`
    names the bad one).

    Parameters
    ----------
    solver : {"auto", "direct", "amg"}
        ``"auto"``: a direct (LU) solve up to the size where multigrid is
        cheaper (:data:`~femnav.linalg.DIRECT_LIMIT`, :data:`~femnav.linalg.DIRECT_LIMIT_3D`),
        else AMG-Krylov.
    tol : float
        Relative residual of the iterative solve (on the scaled system), > 0.
    maxiter : int
        Iteration limit of the AMG-Krylov solve, ≥ 1.
    amg : {"auto", "air", "rs", "sa"}
        Multigrid of the scaled nonsymmetric solve (see :func:`~femnav.linalg.scaled_solve`).
    fitted : bool
        P1 meshes with a state cost: the plane-wave fitted reaction along ∇V,
        re-assembled from the previous sweep's V (keeps V accurate where κh ≫ 1).
    max_sweeps : int
        At most this many sweeps of scaled solves, ≥ 1 (re-scalings of the unknowns;
        with fitting also re-assemblies). Sweeps stop as soon as log Φ spans less
        than e³⁰ (and, fitted, V changes by less than ``fit_rtol``): a larger value
        only lets a hard problem converge. Measured: the κh = 80 and 160 annuli
        converge in 8–9 fitted sweeps, the paper's maze at α = 100 in 6–8.
    fit_rtol : float
        Fitted sweeps stop when V changes by less than this × its range, ≥ 0.
    fit_kh : float
        No fitting where the largest κh is below this (plain lumping is as accurate), ≥ 0.
    monotone : {"auto", True, False}
        P1 only. ``True``: remove every positive off-diagonal entry (the maximum
        principle on any mesh, first order where entries were removed); ``"auto"``:
        repair only where a solve lost positivity (with a warning); ``False``:
        raise a :class:`~femnav.SolverError` instead. ``"auto"`` is the default in
        2D and 3D because it costs nothing where positivity holds: on the 3D shell
        (``tests/benchmarks/monotone_3d.py``, h = 0.4–0.1, α = 0 and 2, wall costs 5
        and 30) it needed no repair, kept every V within the costs and the Galerkin
        accuracy (max nodal error 4.4e-2 → 2.0e-2), while ``True`` left an error of
        0.30–0.48 that does not fall with h (an inconsistent diffusion on every
        tetrahedral row with positive entries, ≈ 3.3 a row).

    Examples
    --------
    >>> import femnav as fn
    >>> opts = fn.SolverOptions(tol=1e-12)
    >>> opts.replace(solver="direct").solver
    'direct'
    >>> fn.SolverOptions.fast().max_sweeps
    6
    """

    solver: Literal["auto", "direct", "amg"] = "auto"
    tol: float = 1e-10
    maxiter: int = 500
    amg: Literal["auto", "air", "rs", "sa"] = "auto"
    fitted: bool = True
    max_sweeps: int = 20
    fit_rtol: float = 1e-4
    fit_kh: float = 0.3
    monotone: bool | Literal["auto"] = "auto"

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ProblemError(f"solver={self.solver!r} is not one of 'auto', 'direct', 'amg'")
        if self.amg not in AMGS:
            raise ProblemError(f"amg={self.amg!r} is not one of 'auto', 'air', 'rs', 'sa'")
        if not any(self.monotone is m or (isinstance(m, str) and self.monotone == m)
                   for m in MONOTONE):
            raise ProblemError(f"monotone={self.monotone!r} must be 'auto', True or False")
        if not isinstance(self.fitted, bool):
            raise ProblemError(f"fitted={self.fitted!r} must be True or False")
        set_ = object.__setattr__  # frozen: store the checked, converted values
        set_(self, "tol", finite("tol", self.tol, 0.0, strict=True))
        set_(self, "maxiter", count("maxiter", self.maxiter, 1, ProblemError))
        set_(self, "max_sweeps", count("max_sweeps", self.max_sweeps, 1, ProblemError))
        set_(self, "fit_rtol", finite("fit_rtol", self.fit_rtol, 0.0))
        set_(self, "fit_kh", finite("fit_kh", self.fit_kh, 0.0))

    def replace(self, **changes: Any) -> SolverOptions:
        """A copy with ``changes`` (checked like new options)."""
        unknown = sorted(set(changes) - set(SOLVER_OPTION_NAMES))
        if unknown:
            raise ProblemError(f"SolverOptions has no option {unknown[0]!r}; accepted: "
                               f"{list(SOLVER_OPTION_NAMES)}")
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The options as keywords."""
        return asdict(self)

    @classmethod
    def fast(cls, **changes: Any) -> SolverOptions:
        """Quicker, looser solves for exploring: ``tol=1e-8``, ``max_sweeps=6``,
        ``fit_rtol=1e-3`` (V to about 1e−3 of its range where fitting matters)."""
        return cls(tol=1e-8, max_sweeps=6, fit_rtol=1e-3).replace(**changes)

    @classmethod
    def accurate(cls, **changes: Any) -> SolverOptions:
        """Tighter solves for validation: ``tol=1e-12``, ``max_sweeps=40``,
        ``fit_rtol=1e-6``, ``maxiter=2000``."""
        return cls(tol=1e-12, max_sweeps=40, fit_rtol=1e-6, maxiter=2000).replace(**changes)


#: the names of :class:`SolverOptions` (the keywords the old solve functions took)
SOLVER_OPTION_NAMES = tuple(f.name for f in fields(SolverOptions))


def options_from(options: SolverOptions | None, legacy: dict[str, Any], where: str,
                 stacklevel: int = 4) -> SolverOptions:
    """``options`` merged with option keywords given the old way (``solve(..., tol=...)``).

    The keywords keep working for one release with a
    :class:`~femnav.errors.FemnavDeprecationWarning` that names the new spelling;
    giving both ``options=`` and a keyword is an error.

    Parameters
    ----------
    options : SolverOptions or None
    legacy : dict
        Only names of :data:`SOLVER_OPTION_NAMES`.
    where : str
        The function's public name, for the messages.
    """
    from ..errors import warn_deprecated

    if options is not None and not isinstance(options, SolverOptions):
        raise ProblemError(f"options={options!r} must be a femnav.SolverOptions")
    if not legacy:
        return SolverOptions() if options is None else options
    if options is not None:
        raise ProblemError(f"{where}: give the solver options either as options= or as "
                           f"keywords, not both (got options= and {sorted(legacy)})")
    spelled = ", ".join(f"{k}={v!r}" for k, v in legacy.items())
    warn_deprecated(f"{where}(..., {spelled})", f"{where}(..., options=fn.SolverOptions({spelled}))",
                    stacklevel=stacklevel)
    return SolverOptions(**legacy)
