"""Paths and rollouts on any field: :func:`descend`, :func:`simulate`, :func:`feynman_kac`
and :func:`certify` ask the field (the :class:`~femnav.field.Field` protocol) and, for a
bare problem, mesh its world."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from ..errors import ProblemError, warn_deprecated
from ..fem import RolloutDomain
from ..field import Field
from ..paths import Certificate, FeynmanKac, PathDomain, Rollouts, TimeFieldMethods, TimeRollouts
from ..paths import certify as paths_certify
from ..paths import feynman_kac as paths_feynman_kac
from ..paths import simulate as paths_simulate
from ..problem import NavigationProblem

__all__ = ["descend", "simulate", "feynman_kac", "certify", "rollouts"]


def _field(field: Any, what: str) -> Any:
    """``field`` if it is a :class:`~femnav.field.Field` or a time field, else a ProblemError."""
    if isinstance(field, TimeFieldMethods) and what == "feynman_kac":
        raise ProblemError("feynman_kac: a time field answers field.feynman_kac(x0, t0, "
                           "n_paths) (Ψ(x0, t0) and its standard error)")
    if not isinstance(field, (Field, TimeFieldMethods)):
        raise ProblemError(f"{what}: field must be a femnav field (the result of fn.solve or "
                           f"fn.load_field), got {type(field).__name__}")
    return field


def _problem_domain(problem: NavigationProblem, domain: PathDomain | None, h: float | None
                    ) -> PathDomain:
    return RolloutDomain.for_problem(problem, h) if domain is None else domain


def descend(field: Field, x0: ArrayLike, **kwargs: Any) -> Any:
    """Gradient-flow paths of V from ``x0 : (K, d)`` or ``(d,)``: ``field.descend(x0, ...)``.

    Mesh and grid fields follow :func:`femnav.paths.descend` (adaptive Heun steps
    along −∇V or G u*); a C-space field certifies every step on the exact
    polygons (:func:`femnav.cspace.descend`).

    Returns
    -------
    Descent, or a list of them
    """
    return _field(field, "descend").descend(x0, **kwargs)


def simulate(field: Field | NavigationProblem, x0: ArrayLike, n_paths: int = 1000,
             **kwargs: Any) -> Rollouts | TimeRollouts:
    """Closed-loop stochastic rollouts from ``x0 : (K, d)``: ``field.simulate(x0, ...)``.

    Parameters
    ----------
    field : Field or NavigationProblem
        A field rolls out under its own u* (or ``policy=``). A problem needs
        ``policy=`` or ``controlled=False``; its world is meshed once (size ``h=``,
        default the world's size / 100) unless ``domain=`` is given.
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    **kwargs
        Those of :func:`femnav.paths.simulate` (``dt``, ``seed``, ``t_max``,
        ``controlled``, ``policy``, ``record``, ``bridge``, ``drift_step``,
        ``wall_step``, ``wall_noise``, ``max_steps``, ``domain``); a problem also
        takes ``h``.

    Returns
    -------
    Rollouts
    """
    if isinstance(field, NavigationProblem):
        dom = _problem_domain(field, kwargs.pop("domain", None), kwargs.pop("h", None))
        return paths_simulate(field, x0, n_paths, domain=dom, **kwargs)
    out: Rollouts | TimeRollouts = _field(field, "simulate").simulate(x0, n_paths=n_paths, **kwargs)
    return out


def feynman_kac(field_or_problem: Field | NavigationProblem, x0: ArrayLike,
                n_paths: int = 10_000, **kwargs: Any) -> FeynmanKac:
    """Ψ(x0) from passive rollouts (see :func:`femnav.paths.feynman_kac`); a problem's
    world is meshed once (size ``h=``) unless ``domain=`` is given."""
    if isinstance(field_or_problem, NavigationProblem):
        kwargs["domain"] = _problem_domain(field_or_problem, kwargs.pop("domain", None),
                                           kwargs.pop("h", None))
    else:
        _field(field_or_problem, "feynman_kac")
    return paths_feynman_kac(field_or_problem, x0, n_paths, **kwargs)


def certify(field: Field, x0: ArrayLike, n_paths: int = 2000, **kwargs: Any) -> Certificate:
    """The optimality certificate of any field (see :func:`femnav.paths.certify`); a time
    field's is :meth:`~femnav.paths.TimeFieldMethods.certify` (``t0=`` among the keywords)."""
    f = _field(field, "certify")
    if isinstance(f, TimeFieldMethods):
        return f.certify(x0, n_paths=n_paths, **kwargs)
    return paths_certify(f, x0, n_paths, **kwargs)


def rollouts(field: Field, x0: ArrayLike, n_paths: int = 1000, **kwargs: Any) -> Rollouts:
    """Deprecated: :func:`simulate` (``policy=None`` for passive paths, a callable for yours)."""
    warn_deprecated("fn.rollouts(field, x0, policy=...)", "fn.simulate(field, x0, policy=...)")
    policy = kwargs.pop("policy", "optimal")
    if not (policy is None or callable(policy) or policy == "optimal"):
        raise ProblemError(f"policy={policy!r} must be 'optimal', None or a callable")
    if policy is None:
        kwargs["controlled"] = False
    elif callable(policy):
        kwargs["policy"] = policy
    out = simulate(field, x0, n_paths, **kwargs)
    if not isinstance(out, Rollouts):  # a time field's paths: the deprecated name never took one
        raise ProblemError("fn.rollouts takes a stationary field; use fn.simulate(field, x0, t0=...)")
    return out
