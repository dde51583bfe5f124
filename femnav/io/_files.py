"""Writing results: VTK export through meshio, always atomically.

Every file is written to a temporary name in the destination folder and
renamed over the destination only when complete, so a failure never leaves a
half-written file and never destroys an earlier one.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import quote

import numpy as np

from ..errors import FemnavError, InputError

__all__ = ["part_array_name", "atomic_path", "field_to_meshio", "check_output_path", "FIELD_FORMATS",
           "remove_live_temporaries", "figure_dir",
           "FIGURE_FORMATS"]

#: file endings ``save_field`` writes (meshio formats that take triangles/tets + data)
FIELD_FORMATS = (".vtu", ".vtk", ".xdmf", ".npz")
#: file endings ``save_figure`` writes (matplotlib's common raster and vector formats)
FIGURE_FORMATS = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff",
                  ".webp")

# temporary files of writes in progress: removed if a termination signal ends the process
_LIVE_TEMPS: set = set()


def figure_dir(argv=None, default: str = "femnav_figures") -> Path:
    """The folder an example writes its figures to: ``--figures DIR`` on its command line,
    else ``./femnav_figures`` (created). The tracked gallery is regenerated on purpose
    only: ``python examples/exNN_*.py --figures examples/figures``."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--figures", default=default)
    args, _ = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.figures)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FemnavError(f"--figures {str(out)!r}: cannot create the folder "
                          f"({exc.strerror or exc})") from None
    return out


def part_array_name(name: str) -> str:
    """The VTK array of a part, ``part:<name>``: percent-encoded where XML would need
    escaping (meshio writes array names into attributes unescaped)."""
    return f"part:{quote(str(name), safe=' _.:-')}"


def check_output_path(path, formats, what="output"):
    """Check before any work that ``path`` can be written: known ending, existing
    writable folder, not a directory. Returns the ``Path``; raises :class:`FemnavError`.

    The folder is tested by creating (and removing) a temporary file in it, which is
    the only test that also catches read-only and pseudo file systems (``/proc``).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{what} {path!r} must be a file name (str or Path) ending in one of "
                         f"{', '.join(formats)}")
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} {str(path)!r} is an existing directory; give a file name")
    if path.suffix.lower() not in formats:
        raise InputError(f"{what} {str(path)!r}: unknown file ending {path.suffix!r}; "
                         f"use one of {', '.join(formats)}")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{what} {str(path)!r}: folder {str(folder)!r} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".femnav-check.", dir=folder)
        os.close(fd)
        os.remove(tmp)
    except OSError as exc:
        raise FemnavError(f"{what} {str(path)!r}: cannot write in folder {str(folder)!r} "
                          f"({exc.strerror or exc})") from None
    return path


@contextmanager
def atomic_path(path):
    """Context manager giving a temporary path beside ``path``; renamed on success.

    Examples
    --------
    >>> with atomic_path("out.png") as tmp:      # doctest: +SKIP
    ...     fig.savefig(tmp)
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FemnavError(f"output folder {str(folder)!r} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=folder)
    except OSError as exc:
        raise FemnavError(f"cannot write in folder {str(folder)!r} ({exc.strerror or exc})") \
            from None
    os.close(fd)
    _LIVE_TEMPS.add(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    finally:
        _LIVE_TEMPS.discard(tmp)


def remove_live_temporaries():
    """Remove the temporary files of writes still in progress (signal handlers call this)."""
    for tmp in list(_LIVE_TEMPS):
        try:
            os.remove(tmp)
        except OSError:
            pass
        _LIVE_TEMPS.discard(tmp)


def field_to_meshio(field):
    """The field as a :class:`meshio.Mesh`: triangles (or tets) plus boundary facets.

    Point data: ``Psi``, ``V``, ``grad_V`` (3 components); cell data ``part``
    (−1 on cells, the part index on boundary facets) and, for each part name,
    ``part:<name>`` (1 on that part's facets; the name percent-encoded where XML would
    need escaping).
    """
    import meshio

    mesh = field.mesh
    nv = mesh.nvertices
    d = mesh.dim()
    p = mesh.p[:, :nv].T
    pts = np.c_[p, np.zeros((nv, 3 - d))] if d < 3 else p
    V = field.V[:nv]
    g = field.nodal_gradient if field.order == 1 else field.gradient(p)
    g3 = np.c_[g, np.zeros((nv, 3 - d))] if d < 3 else g
    cell_type = {2: "triangle", 3: "tetra"}[d]
    facet_type = {2: "line", 3: "triangle"}[d]
    names = list(mesh.boundaries)
    fac, part = [], []
    for k, name in enumerate(names):
        f = mesh.boundaries[name]
        fac.append(field.wmesh.facets[:, f].T)
        part.append(np.full(len(f), k))
    cells = [(cell_type, mesh.t.T)]
    cdata = [np.full(mesh.nelements, -1)]
    if fac:
        cells.append((facet_type, np.vstack(fac)))
        cdata.append(np.concatenate(part))
    # VTU keeps no field data, so each name also gets a 0/1 cell array "part:<name>"
    cell_data = {"part": cdata}
    for k, n in enumerate(names):
        # an XML attribute: meshio writes names unescaped, so ", <, & and the like are
        # percent-encoded (the names themselves travel in the JSON field data)
        cell_data[part_array_name(n)] = [(c == k).astype(np.int8) for c in cdata]
    return meshio.Mesh(
        pts, cells,
        point_data={"Psi": np.exp(-V / field.lam), "V": V, "grad_V": g3},
        cell_data=cell_data,
    )
