"""The one front door: :func:`solve` dispatches a problem to the discretisation of its world."""

from __future__ import annotations

from typing import Any, Literal, cast, overload

from ..cspace import CSpace, CSpaceMesh, solve_cspace_problem
from ..errors import ProblemError
from ..fem import DEFAULT_H_DIVISOR, NavigationField, TimeField, solve_adaptive, solve_horizon, solve_mesh
from ..field import Field
from ..geometry import ImplicitWorld
from ..grid import GridField, GridTimeField, solve_fdm, solve_horizon_grid, solve_implicit
from ..linalg import SOLVER_OPTION_NAMES, SolverOptions, options_from
from ..mesh import WorldMesh
from ..problem import NavigationProblem

__all__ = ["solve", "DEFAULT_H_DIVISOR", "ADAPT_KEYS", "DISCRETISATION_KEYWORDS"]

#: the keys ``adapt=`` accepts (those of :func:`femnav.fem.solve_adaptive`)
ADAPT_KEYS = ("tol", "norm", "max_unknowns", "max_steps", "theta", "curvature_tol",
              "callback", "solve_tol", "warm", "margin")

#: per kind of world, the keywords of its discretisation beside ``h``, ``order``,
#: ``mesh``, ``options`` and ``adapt``
DISCRETISATION_KEYWORDS = {
    "mesh": ("goal_h", "max_elements", "mesher", "initial", "scheme"),
    "grid": ("scheme", "max_nodes", "shortley_weller", "ghost_nodes"),
    "cspace": ("n_theta", "check_layer"),
}
HORIZON_KEYWORDS = ("dt", "time_scheme", "goal_h", "max_bytes")
_SCHEMES = {"mesh": ("upwind", "fdm"), "grid": ("upwind", "semi-lagrangian")}


def _kind(world: Any) -> str:
    if isinstance(world, CSpace):
        return "cspace"
    if isinstance(world, ImplicitWorld):
        return "grid"
    return "mesh"


# for type checkers: scheme="fdm" gives the baseline's GridField, any other scheme a Field
# (``scheme`` is one of the discretisation keywords the implementation takes in **kwargs)
@overload
def solve(problem: NavigationProblem, h: Any = None, *, order: int = 1,
          mesh: WorldMesh | CSpaceMesh | None = None, options: SolverOptions | None = None,
          adapt: dict[str, Any] | None = None, scheme: Literal["fdm"],
          **kwargs: Any) -> GridField: ...


@overload
def solve(problem: NavigationProblem, h: Any = None, *, order: int = 1,
          mesh: WorldMesh | CSpaceMesh | None = None, options: SolverOptions | None = None,
          adapt: dict[str, Any] | None = None,
          scheme: Literal["upwind", "semi-lagrangian"] = "upwind", **kwargs: Any) -> Field: ...


@overload
def solve(problem: NavigationProblem, h: Any = None, *, order: int = 1,
          mesh: WorldMesh | CSpaceMesh | None = None, options: SolverOptions | None = None,
          adapt: dict[str, Any] | None = None, scheme: str = "upwind",
          **kwargs: Any) -> Field | GridField: ...


def solve(problem: NavigationProblem, h: Any = None, *, order: int = 1,
          mesh: WorldMesh | CSpaceMesh | None = None, options: SolverOptions | None = None,
          adapt: dict[str, Any] | None = None, **kwargs: Any
          ) -> Field | GridField | TimeField | GridTimeField:
    """Solve a navigation problem; return its field (see :class:`femnav.field.Field`).

    The problem's world chooses the discretisation:

    * :class:`~femnav.World`, :class:`~femnav.World3D`: a body-fitted P1/P2 mesh, a
      :class:`~femnav.fem.NavigationField`;
    * :class:`~femnav.ImplicitWorld` (2–6D): a Cartesian grid, a
      :class:`~femnav.grid.GridFieldND`;
    * :class:`~femnav.CSpace` (an SE(2) robot): a periodic (x, y, θ) mesh, a
      :class:`~femnav.cspace.CSpaceField`.

    Parameters
    ----------
    problem : NavigationProblem
    h : float, optional
        Mesh size (grid spacing: one number or one per axis). Default: the
        world's size / :data:`DEFAULT_H_DIVISOR` (a C-space: its scale / 40).
    order : {1, 2}
        P1 (maximum principle) or P2 (isoparametric) on meshes; grids and C-spaces
        are first order.
    mesh : WorldMesh or CSpaceMesh, optional
        A mesh to solve on instead of meshing the world.
    options : SolverOptions, optional
        How the linear systems are solved (default ``SolverOptions()``; see
        :meth:`SolverOptions.fast` and :meth:`SolverOptions.accurate`).
    adapt : dict, optional
        Meshes of 2D worlds only: adaptive refinement from the uniform mesh of
        size ``h``, with the keys :data:`ADAPT_KEYS` of
        :func:`~femnav.fem.solve_adaptive` (``tol`` required). The field's
        ``info["adapt"]`` holds the sequence.
    **kwargs
        The discretisation's own keywords (:data:`DISCRETISATION_KEYWORDS`):
        meshes ``goal_h``, ``max_elements``, ``mesher``, ``initial`` (a warm
        start; see :func:`~femnav.fem.solve_mesh`) and ``scheme`` (``"fdm"``: the
        paper's finite-difference baseline on a grid, :func:`~femnav.grid.solve_fdm`);
        grids ``scheme`` (``"upwind"`` or ``"semi-lagrangian"``), ``max_nodes``,
        ``shortley_weller``, ``ghost_nodes`` (see :func:`~femnav.grid.solve_implicit`);
        C-spaces ``n_theta``. The solver options given as keywords (``tol=...``)
        still work for one release, with a
        :class:`~femnav.errors.FemnavDeprecationWarning`.

    Returns
    -------
    Field
        A :class:`~femnav.fem.NavigationField`, :class:`~femnav.grid.GridFieldND`
        or :class:`~femnav.cspace.CSpaceField` (``scheme="fdm"``: the baseline's
        :class:`~femnav.grid.GridField`, a view with values and controls only).

    Raises
    ------
    ProblemError
        Bad input: a problem that is not a :class:`~femnav.NavigationProblem`, a
        bad ``h``, ``order``, keyword or option, ``adapt`` where it does not apply.
    MeshError
        A mesher failure or a mesh over its budget.
    SolverError
        A solve that does not converge or loses positivity.

    Examples
    --------
    >>> import femnav as fn
    >>> world = fn.World(domain=fn.box((0, 0), (4, 4)),
    ...                  obstacles={"pillar": fn.disc((2, 2), 0.6)},
    ...                  goals={"dock": fn.disc((3.5, 3.5), 0.3)})
    >>> problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0,
    ...                                costs={"dock": 0.0, "obstacle": 10.0, "wall": 10.0})
    >>> field = fn.solve(problem, h=0.2)
    >>> bool(field.value([0.5, 0.5]) < 10.0)
    True
    """
    if not isinstance(problem, NavigationProblem):
        raise ProblemError(f"problem must be a femnav.NavigationProblem, got "
                           f"{type(problem).__name__} (build one: fn.NavigationProblem(world, "
                           "sigma=..., lam=..., costs=...))")
    legacy = {k: kwargs.pop(k) for k in SOLVER_OPTION_NAMES if k in kwargs}
    opts = options_from(options, legacy, "fn.solve")
    kind = _kind(problem.world)
    if problem.horizon is not None:
        return _horizon(problem, h, kind, order, mesh, opts, adapt, kwargs)
    if "dt" in kwargs or "time_scheme" in kwargs:
        raise ProblemError("dt= and time_scheme= are for problems with a horizon: build the "
                           "problem with horizon=T and terminal_cost=...")
    unknown = sorted(set(kwargs) - set(DISCRETISATION_KEYWORDS[kind]))
    if unknown:
        other = [k for k, v in DISCRETISATION_KEYWORDS.items() if unknown[0] in v]
        where = f" (it belongs to {other[0]} worlds)" if other else ""
        raise ProblemError(f"solve got the keyword {unknown[0]!r}{where}; a "
                           f"{type(problem.world).__name__} accepts h, order, mesh, options, "
                           f"{'adapt, ' if kind == 'mesh' else ''}"
                           f"{', '.join(DISCRETISATION_KEYWORDS[kind])}")
    if order not in (1, 2):
        raise ProblemError(f"order={order!r} must be 1 or 2")
    scheme = kwargs.pop("scheme", "upwind")
    if kind in _SCHEMES and scheme not in _SCHEMES[kind]:
        where = ("; only an ImplicitWorld's grid has a semi-Lagrangian scheme"
                 if scheme == "semi-lagrangian" else "")
        raise ProblemError(f"scheme={scheme!r} is not one of "
                           f"{', '.join(map(repr, _SCHEMES[kind]))} on a "
                           f"{type(problem.world).__name__}{where}")
    if adapt is not None and (kind != "mesh" or scheme != "upwind"):
        raise ProblemError(f"adapt= refines meshes of 2D Worlds; a {type(problem.world).__name__}"
                           f"{' with scheme=' + repr(scheme) if kind == 'mesh' else ''} "
                           "has no adaptive solve (leave adapt out)")
    if kind == "cspace":
        if order != 1:
            raise ProblemError("a C-space is solved with P1 elements: order=1")
        if mesh is not None and not isinstance(mesh, CSpaceMesh):
            raise ProblemError(f"mesh={mesh!r} must be a CSpaceMesh (femnav.cspace.mesh_cspace)")
        return solve_cspace_problem(problem, h, mesh=mesh, options=opts, **kwargs)
    if kind == "grid":
        if mesh is not None or order != 1:
            raise ProblemError("an ImplicitWorld is solved on a Cartesian grid: no mesh=, order=1")
        return solve_implicit(problem, problem.world.scale / DEFAULT_H_DIVISOR if h is None else h,
                              scheme=scheme, options=opts, **kwargs)
    if scheme == "fdm":
        if mesh is not None or order != 1 or kwargs:
            raise ProblemError("scheme='fdm' is the finite-difference baseline on a grid of "
                               "spacing h: no mesh=, order=1, no mesh keywords")
        if h is None:
            raise ProblemError("scheme='fdm' needs the grid spacing h")
        return solve_fdm(problem, h, options=opts)
    if adapt is not None:
        return _adaptive(problem, h, mesh, order, opts, adapt, kwargs)
    # a CSpaceMesh is refused above only for C-spaces; here it is passed on unchecked
    return solve_mesh(problem, h, order=order, mesh=cast("WorldMesh | None", mesh), options=opts,
                      **kwargs)


def _horizon(problem: NavigationProblem, h: Any, kind: str, order: int, mesh: Any,
             opts: SolverOptions, adapt: Any, kwargs: dict[str, Any]
             ) -> TimeField | GridTimeField:
    """``solve`` of a problem with a horizon: :func:`~femnav.fem.solve_horizon` (meshes) or
    :func:`~femnav.grid.solve_horizon_grid` (ImplicitWorlds)."""
    if kind == "grid":
        if mesh is not None or order != 1 or adapt is not None:
            raise ProblemError("an ImplicitWorld is solved on a Cartesian grid: no mesh=, "
                               "order=1, no adapt=")
        accepted = ("dt", "time_scheme", "max_bytes", "max_nodes", "shortley_weller",
                    "ghost_nodes")
        bad = sorted(set(kwargs) - set(accepted))
        if bad:
            raise ProblemError(f"solve got the keyword {bad[0]!r}; a problem with a horizon "
                               f"on an ImplicitWorld accepts h, options, {', '.join(accepted)}")
        scheme = kwargs.pop("time_scheme", "euler")
        grid_field: GridTimeField = solve_horizon_grid(
            problem, problem.world.scale / DEFAULT_H_DIVISOR if h is None else h,
            options=opts, scheme=scheme, **kwargs)
        return grid_field
    if kind != "mesh":
        raise ProblemError(f"a horizon is solved on meshes of 2D and 3D Worlds; a "
                           f"{type(problem.world).__name__} has no finite-horizon solve yet")
    if order != 1 or adapt is not None:
        raise ProblemError("a finite-horizon solve is P1 on a fixed mesh: order=1, no adapt=")
    bad = sorted(set(kwargs) - set(HORIZON_KEYWORDS))
    if bad:
        raise ProblemError(f"solve got the keyword {bad[0]!r}; a problem with a horizon accepts "
                           f"h, mesh, options, {', '.join(HORIZON_KEYWORDS)}")
    scheme = kwargs.pop("time_scheme", "euler")
    field: TimeField = solve_horizon(problem, h, mesh=mesh, options=opts, scheme=scheme, **kwargs)
    return field


def _adaptive(problem: NavigationProblem, h: Any, mesh: Any, order: int, opts: SolverOptions,
              adapt: Any, kwargs: dict[str, Any]) -> NavigationField:
    """``solve(adapt=...)``: the adaptive loop of :func:`~femnav.fem.solve_adaptive`."""
    if not isinstance(adapt, dict) or "tol" not in adapt:
        raise ProblemError(f"adapt={adapt!r} must be a dict with at least 'tol', e.g. "
                           "adapt={'tol': 1e-3}; accepted keys: " + ", ".join(ADAPT_KEYS))
    bad = sorted(set(adapt) - set(ADAPT_KEYS))
    if bad:
        raise ProblemError(f"adapt: unknown key {bad[0]!r}; accepted keys: {', '.join(ADAPT_KEYS)}")
    if mesh is not None or kwargs.get("goal_h") is not None:
        raise ProblemError("adapt= makes its own meshes: give h (the first mesh size), "
                           "not mesh= or goal_h=")
    extra = {k: v for k, v in kwargs.items() if k != "goal_h" and v is not None}
    h0 = problem.world.scale / DEFAULT_H_DIVISOR if h is None else h
    return solve_adaptive(problem, h0, **adapt, order=order, options=opts, **extra)
