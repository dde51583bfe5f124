"""What every stored field shares: the format tag, the stored problem, and the checks of a file's keys.

A field file (``.npz``, or the field data of a ``.vtu``) is a JSON description
``meta`` plus named arrays. The readers look both up through :class:`FileKeys`,
so a key that a truncated or hand-edited file lacks is a
:class:`~femnav.FemnavError` naming the key (not a ``KeyError``), and build the
problem through :func:`stored_problem`, which checks λ, Σ, R and G as a
constructed :class:`~femnav.NavigationProblem` would.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import finite, psd, spd
from ..errors import FemnavError

__all__ = ["FORMAT", "StoredProblem", "NotStored", "FileKeys", "plain_costs",
           "missing_callables", "stored_problem", "file_array", "frame_meta", "stored_frame"]

FORMAT = "femnav-field/1"


class FileKeys(dict):
    """The ``meta`` entries or arrays of a field file: a missing key is a
    :class:`~femnav.FemnavError` naming it and the file."""

    def __init__(self, values: dict, source: str, what: str = "key"):
        super().__init__(values)
        self.source, self.what = source, what

    def __missing__(self, key):
        raise FemnavError(f"{self.source!r}: {self.what} {key!r} is missing (a truncated, "
                          "edited or foreign field file); save the field again")


def file_array(arrays: FileKeys, key: str, kinds: str = "iuf", shape=None,
               finite_values: bool = False) -> np.ndarray:
    """The array ``key`` of a field file, checked.

    Parameters
    ----------
    arrays : FileKeys
    key : str
    kinds : str
        Accepted ``dtype.kind`` letters (``"iuf"``: real numbers, ``"b"``: bool).
    shape : tuple of int, optional
        The expected shape.
    finite_values : bool
        Refuse NaN and inf.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    FemnavError
        Naming the key and the file.
    """
    a = arrays[key]
    bad = None
    if a.dtype.kind not in kinds:
        bad = f"dtype {a.dtype} (expected {'bool' if kinds == 'b' else 'real numbers'})"
    elif shape is not None and a.shape != tuple(shape):
        bad = f"shape {a.shape}, expected {tuple(shape)}"
    elif finite_values and not np.all(np.isfinite(a)):
        bad = "NaN or inf values"
    if bad:
        raise FemnavError(f"{arrays.source!r}: key {key!r} has {bad}; the file was edited or "
                          "damaged")
    return a


class NotStored:
    """Stands in for a callable that was not saved; calling it says so."""

    def __init__(self, what: str, source: str):
        self.what, self.source = what, source

    def __call__(self, *args, **kwargs):
        raise FemnavError(f"this field was loaded from {self.source!r}; its {self.what} was a "
                          "Python callable and is not stored in the file: rebuild the problem "
                          "and solve (or save) again to use it")

    def __repr__(self):
        return f"<{self.what}: not stored in {self.source}>"


@dataclass(frozen=True, eq=False)
class StoredProblem:
    """The plain parameters of a stored field's problem (what the field's queries use).

    Attributes
    ----------
    world : StoredWorld, CSpace or StoredImplicitWorld
    sigma : (d, d) float
    lam : float
    alpha : float
    costs : dict of str to float
        Constant boundary costs by part name.
    R : (m, m) float
    G : None or (d, m) float
    missing : tuple of str
        The features that were callables and were not stored.
    source : str
    """

    world: object
    sigma: np.ndarray
    lam: float
    alpha: float
    costs: dict
    R: np.ndarray
    G: object = None
    missing: tuple = ()
    source: str = ""
    degenerate: bool = False
    horizon: object = None  # a finite-horizon field's T (see ._store_horizon)
    terminal_cost: object = None
    moving: dict = field(default_factory=dict)  # moving parts are never stored
    q: object = field(default=None, init=False)
    drift: object = field(default=None, init=False)

    def __post_init__(self):
        for what in ("q", "drift"):
            if what in self.missing:
                object.__setattr__(self, what, NotStored(
                    "state cost q(x)" if what == "q" else "drift f(x)", self.source))

    @property
    def dim(self) -> int:
        return self.world.dim

    @property
    def control_cost(self) -> np.ndarray:
        return self.R

    @property
    def singular(self) -> bool:
        ev = np.linalg.eigvalsh(self.sigma)
        return bool(ev[0] <= 1e-12 * ev[-1])

    def cost_of(self, part: str):
        if part not in self.costs:
            NotStored(f"boundary cost of {part!r}", self.source)()
        return self.costs[part]

    def boundary_cost(self, part: str, x) -> np.ndarray:
        return np.full(len(x), float(self.cost_of(part)))

    dirichlet_cost = boundary_cost

    def state_cost(self, x) -> np.ndarray:
        if self.q is not None:
            return self.q(x)
        return np.full(len(x), self.alpha)

    def drift_at(self, x) -> np.ndarray:
        if self.drift is not None:
            return self.drift(x)
        return np.zeros_like(np.asarray(x, float))


def plain_costs(problem, names) -> tuple[dict, list]:
    """Constant costs per part, and the names whose cost is not a constant.

    Parameters
    ----------
    problem : NavigationProblem or StoredProblem
    names : sequence of str

    Returns
    -------
    costs : dict of str to float
    missing : list of str
        ``"cost of 'name'"`` per part whose cost is a callable, a condition or unknown.
    """
    costs, missing = {}, []
    for name in names:
        try:
            c = problem.cost_of(name)
        except Exception:  # a part the problem does not know (e.g. from a loaded mesh)
            missing.append(f"cost of {name!r}")
            continue
        if isinstance(c, (int, float, np.integer, np.floating)) and not isinstance(c, bool):
            costs[name] = float(c)
        else:
            missing.append(f"cost of {name!r}")
    return costs, missing


def missing_callables(problem, G) -> list[str]:
    """``"q"``, ``"drift"``, ``"G"``: the callables of ``problem`` (and the field's ``G``)
    that a file cannot hold."""
    out = [what for what in ("q", "drift") if getattr(problem, what, None) is not None]
    if callable(G):
        out.append("G")
    return out


def stored_problem(world, meta: FileKeys, arrays: FileKeys) -> StoredProblem:
    """The :class:`StoredProblem` of a file's ``meta`` and arrays, checked like a new
    :class:`~femnav.NavigationProblem`: λ > 0, α ≥ 0, Σ symmetric positive definite
    (semi-definite for a degenerate problem), R positive definite, G finite
    ``(d, m)``, finite costs.

    Parameters
    ----------
    world : StoredWorld, CSpace or StoredImplicitWorld
    meta : FileKeys
        With ``dim``, ``lam``, ``alpha``, ``costs``, ``missing``, ``degenerate``.
    arrays : FileKeys
        With ``sigma``, ``R`` and optionally ``G``.

    Returns
    -------
    StoredProblem

    Raises
    ------
    FemnavError
        Naming the key and the file.
    """
    src = arrays.source

    def err(key):
        return lambda msg: FemnavError(f"{src!r}: key {key!r}: {msg}")

    d = int(finite("dim", meta["dim"], 1, error=err("dim")))
    lam = finite("lam", meta["lam"], 0.0, strict=True, error=err("lam"))
    alpha = finite("alpha", meta["alpha"], 0.0, error=err("alpha"))
    degenerate = meta["degenerate"]
    if not isinstance(degenerate, bool):
        raise err("degenerate")(f"{degenerate!r} is not true or false")
    sigma = (psd if degenerate else spd)("sigma", arrays["sigma"], d, error=err("sigma"))
    R = np.asarray(arrays["R"])
    R = spd("R", R, R.shape[0] if R.ndim == 2 else 1, error=err("R"))
    G = arrays.get("G")
    if G is not None:
        G = file_array(arrays, "G", shape=(d, len(R)), finite_values=True).astype(float)
    costs = meta["costs"]
    if not isinstance(costs, dict):
        raise err("costs")(f"{costs!r} is not a mapping part -> cost")
    costs = {str(k): finite(f"costs[{k!r}]", v, error=err("costs")) for k, v in costs.items()}
    return StoredProblem(world, sigma, lam, alpha, costs, R, G, tuple(meta["missing"]), src,
                         degenerate)


def frame_meta(world) -> dict | None:
    """The JSON description of a map world's :class:`~femnav.MapFrame` (None without one)."""
    frame = getattr(world, "frame", None)
    if frame is None:
        return None
    return {"resolution": float(frame.resolution), "shape": [int(v) for v in frame.shape],
            "origin": [float(v) for v in frame.origin]}


def stored_frame(meta: FileKeys):
    """The :class:`~femnav.MapFrame` a field file keeps (None when it has none)."""
    from ..geometry import MapFrame

    spec = meta.get("frame")
    if spec is None:
        return None
    try:
        return MapFrame(spec["resolution"], tuple(spec["shape"]), tuple(spec["origin"]))
    except (FemnavError, KeyError, TypeError, ValueError) as exc:
        raise FemnavError(f"{meta.source!r}: key 'frame' = {spec!r} is no map frame ({exc}); "
                          "the file was edited or damaged") from None
