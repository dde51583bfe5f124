"""femnav's own field file (``.npz``): save a solved field, load it back without the World.

A ``.vtu`` written by :func:`save_field` loads back too: beside Ψ, V and ∇V for
ParaView it carries the same description as a UInt8 field-data array
``femnav_meta`` (JSON) and the blend θ as point data; it holds vertex values
only, so a P2 field comes back as P1 (:mod:`._vtu`).

A robot that drives with a field needs V, the mesh it lives on, the part names
of its boundary, and the problem's plain parameters (λ, Σ, R, a constant G, α,
constant costs) — not the CSG recipe of the world or the user's callables.
:func:`save_npz` stores exactly those (arrays only; read back with
``allow_pickle=False``, so a field file cannot run code), and :func:`load_field`
returns a :class:`~femnav.NavigationField` whose ``value``, ``gradient``,
``control``, ``contains``, ``descend`` and ``simulate`` answer as the original
did. What cannot be stored — a drift, a state cost q(x), cost functions, a
state-dependent G — is named by a :class:`~femnav.FemnavWarning` at saving, and a
loaded field raises a :class:`~femnav.FemnavError` naming it when asked for
something that needs it (e.g. rollouts with the missing drift).

Without the world's shapes, a loaded field classifies a point outside the mesh
by the part of the nearest boundary facet (the original used the exact shapes;
the two agree except within about h of a curved boundary or of where two parts
meet).

Three kinds of field are stored: mesh fields and C-space fields
(:mod:`._store_mesh`), and the n-D grid fields of an ImplicitWorld
(:mod:`._store_grid`, ``.npz`` only: their world's part functions come back as
interpolants of their values at the grid nodes).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from .._version import __version__
from ..cspace import CSpaceField
from ..errors import FemnavError, FemnavWarning, ProblemError, InputError
from ..field import Field
from ..grid import GridFieldND
from ._files import FIELD_FORMATS, atomic_path, check_output_path
from ._store_grid import grid_meta, load_grid_field
from ._store_horizon import TIME_FIELDS, horizon_meta, load_horizon_field
from ._store_mesh import StoredWorld, cspace_meta, load_cspace_field, load_mesh_field, mesh_meta
from ._stored import FORMAT, FileKeys, StoredProblem
from ._vtu import read_vtu, write_paraview

__all__ = ["save_field", "save_npz", "load_field", "StoredProblem", "StoredWorld", "FORMAT"]


def save_npz(fld: Field, path: str | Path) -> Path:
    """Write ``fld`` to femnav's own field file ``path`` (``.npz``), atomically.

    Parameters
    ----------
    fld : NavigationField, CSpaceField or GridFieldND
        A C-space field stores its C-space too (the polygons its pose tests use:
        see :mod:`femnav.cspace`'s stored form), its 2D mesh, θ layers and node
        labels; a grid field its nodes' arrays and each part's function sampled
        at the nodes (see :mod:`._store_grid`).
    path : str or Path
        Ends in ``.npz``.

    Returns
    -------
    Path

    Warns
    -----
    FemnavWarning
        Naming each feature that is a callable and is therefore not stored.
    """
    path = check_output_path(path, (".npz",), "field file")
    if isinstance(fld, TIME_FIELDS):
        meta, arrays = horizon_meta(fld)
    elif isinstance(fld, CSpaceField):
        meta, arrays = cspace_meta(fld)
    elif isinstance(fld, GridFieldND):
        meta, arrays = grid_meta(fld)
    else:
        meta, arrays = mesh_meta(fld)
    if meta["missing"]:
        warnings.warn(f"{path.name}: not stored (Python callables): "
                      f"{', '.join(meta['missing'])}; a loaded field answers value, gradient, "
                      "control and contains, and raises where these are needed",
                      FemnavWarning, stacklevel=3)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
    return path


#: an archive may inflate to at most this many times its size on disk, plus 64 MiB: a field
#: file's arrays (coordinates, cells, values) compress a few times at most; the 1.6 MB zip
#: bomb of the hostile-input catalogue inflates 1100× (to 1.75 GiB)
MAX_INFLATION = 200
MAX_ARCHIVE_BYTES = 16 << 30  # and never more than 16 GiB whatever the file's size


def check_archive(path: Path) -> None:
    """Refuse an ``.npz`` whose members would inflate past the budget, before reading any.

    Raises
    ------
    InputError
        Not a zip archive, or members whose sizes exceed ``MAX_INFLATION`` × the file
        size + 64 MiB (or ``MAX_ARCHIVE_BYTES``).
    """
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            total = sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise InputError(f"{str(path)!r} is not a femnav field file (not a readable .npz "
                         f"archive: {exc})") from None
    budget = min(MAX_ARCHIVE_BYTES, MAX_INFLATION * path.stat().st_size + (64 << 20))
    if total > budget:
        raise InputError(f"{str(path)!r}: its arrays would inflate to {total / 2**20:.0f} MiB, "
                         f"more than {budget / 2**20:.0f} MiB for a {path.stat().st_size} byte "
                         "file; refused unread (a corrupt or hostile archive)")


def load_field(path: str | Path) -> Field:
    """Read a field written by ``field.save("f.npz")`` or ``field.save("f.vtu")``; no
    World or callables needed.

    A ``.vtu`` holds V at the mesh vertices only: a P2 field comes back as the P1
    field of its vertex values (``info["loaded_as"]`` says so); ``.npz`` is exact.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    NavigationField, CSpaceField or GridFieldND
        With a :class:`StoredProblem`; ``field.problem.missing`` lists what was not stored.
        A C-space field comes back as a :class:`~femnav.cspace.CSpaceField` on its
        rebuilt C-space (whose pose tests are the original's), a grid field as a
        :class:`~femnav.grid.GridFieldND` on a stored ImplicitWorld whose part
        functions interpolate their values at the grid nodes.

    Raises
    ------
    FemnavError
        A missing, truncated or foreign file, one of a newer format, or a key that
        is missing or inconsistent (named).
    """
    if not isinstance(path, (str, Path)):
        raise InputError(f"field file {path!r} must be a file name (str or Path)")
    path = Path(path)
    if not path.is_file():
        raise InputError(f"field file {str(path)!r} does not exist or is not a file")
    if path.suffix.lower() == ".vtu":
        arrays, meta = read_vtu(path)
    else:
        check_archive(path)  # sizes before inflating (a zip bomb is refused unread)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            meta = json.loads(str(arrays.pop("meta")))
        except Exception as exc:
            raise InputError(f"{str(path)!r} is not a femnav field file ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{str(path)!r} is not a femnav field file (its meta is no mapping)")
    if meta.get("format") != FORMAT:
        raise FemnavError(f"{str(path)!r}: format {meta.get('format')!r}; this femnav "
                          f"({__version__}) reads {FORMAT!r}")
    meta, arrays = FileKeys(meta, str(path), "meta entry"), FileKeys(arrays, str(path))
    kind = meta.get("kind", "mesh")
    if kind == "cspace":
        return load_cspace_field(meta, arrays)
    if kind == "grid":
        return load_grid_field(meta, arrays)
    if kind in ("horizon", "grid_horizon"):
        return load_horizon_field(meta, arrays)
    return load_mesh_field(meta, arrays)


def save_field(field: Field, path: str | Path) -> Path:
    """Write ``field`` to ``path``, atomically: ``.vtu`` / ``.vtk`` / ``.xdmf`` for ParaView
    (Ψ, V, ∇V, part names), or ``.npz``, femnav's own file that
    :func:`~femnav.load_field` reads back.

    Parameters
    ----------
    field : NavigationField, CSpaceField or GridFieldND
        A C-space field's ParaView file is that of its extruded field
        (:attr:`~femnav.cspace.CSpaceField.nav`: the unreduced tetrahedral mesh in
        scaled coordinates); a grid field is written as ``.npz`` only.
    path : str or Path

    Returns
    -------
    Path

    Raises
    ------
    ProblemError
        A grid field and another ending than ``.npz``.
    FemnavError
        An unknown ending, a folder that cannot be written, a failed write.
    """
    if isinstance(field, TIME_FIELDS) and Path(path).suffix.lower() != ".npz":
        raise ProblemError(f"field file {str(path)!r}: a finite-horizon field (TimeField) is "
                           f"saved as femnav's own '.npz' only, got {Path(path).suffix!r}")
    if isinstance(field, GridFieldND) and Path(path).suffix.lower() != ".npz":
        raise ProblemError(f"field file {str(path)!r}: a grid field (GridFieldND) is saved as "
                           f"femnav's own '.npz' only, got {Path(path).suffix!r}; use a name "
                           "ending in .npz (to_grid() gives arrays for other tools)")
    path = check_output_path(path, FIELD_FORMATS, "field file")
    if path.suffix.lower() == ".npz":  # femnav's own format: loads back (load_field)
        return save_npz(field, path)
    return write_paraview(field.nav if isinstance(field, CSpaceField) else field, path)
