"""ParaView files of a mesh field (``.vtu`` / ``.vtk`` / ``.xdmf``) and reading a femnav ``.vtu`` back.

Beside Ψ, V and ∇V (:func:`~femnav.io.field_to_meshio`) a ``.vtu`` carries the
field's stored description (:func:`~._store_mesh.mesh_meta`) as the UInt8
field-data array ``femnav_meta`` (JSON) and the blend θ as point data, which
is what :func:`read_vtu` gives back in the layout of the ``.npz`` file. It holds
vertex values only, so a P2 field comes back as P1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import FemnavError, InputError
from ._files import part_array_name, atomic_path, field_to_meshio
from ._store_mesh import mesh_meta

if TYPE_CHECKING:
    from ..fem import NavigationField

__all__ = ["VTU_META", "write_paraview", "read_vtu"]

#: the name of the field-data array holding a ``.vtu``'s femnav description
VTU_META = "femnav_meta"


def write_paraview(field: NavigationField, path: Path) -> Path:
    """Write the mesh field ``field`` to ``path`` (``.vtu``, ``.vtk`` or ``.xdmf``,
    already checked), atomically; a ``.vtu`` also gets what :func:`read_vtu` needs.

    Parameters
    ----------
    field : NavigationField
    path : Path

    Returns
    -------
    Path

    Raises
    ------
    FemnavError
        meshio failed to write.
    """
    import meshio

    m = field_to_meshio(field)
    vtu = path.suffix.lower() == ".vtu"
    if vtu:  # what load_field needs, beside what ParaView shows
        meta, arrays = mesh_meta(field)
        nv = field.mesh.nvertices
        meta.update(order=1, stored_order=field.order,
                    **{k: arrays[k].tolist() for k in ("sigma", "R", "G") if k in arrays})
        m.point_data["femnav_theta"] = np.asarray(arrays["theta"], float)[:nv]
        if "rates" in arrays:  # q and the drift at the vertices: the layer rule's
            m.point_data["femnav_rates"] = np.asarray(arrays["rates"], float)
    with atomic_path(path) as tmp:
        try:
            meshio.write(tmp, m, file_format={".vtu": "vtu", ".vtk": "vtk",
                                              ".xdmf": "xdmf"}[path.suffix.lower()])
            if vtu:
                _add_field_data(tmp, json.dumps(meta).encode())
        except FemnavError:
            raise
        except Exception as exc:
            raise FemnavError(f"cannot write {str(path)!r}: {exc}") from exc
    return path


def _add_field_data(path, payload: bytes):
    """Put ``payload`` into a written ``.vtu`` as the UInt8 field-data array
    ``femnav_meta`` (meshio writes no field data to VTU; ParaView lists it)."""
    text = Path(path).read_text()
    tag = "<UnstructuredGrid>"
    i = text.index(tag) + len(tag)
    arr = (f'<FieldData><DataArray type="UInt8" Name="{VTU_META}" '
           f'NumberOfTuples="{len(payload)}" format="ascii">{" ".join(map(str, payload))}'
           "</DataArray></FieldData>")
    Path(path).write_text(text[:i] + arr + text[i:])


def _refuse_hostile_xml(path: Path, chunk: int = 1 << 20) -> None:
    """A femnav ``.vtu`` (meshio's XML) declares no document type and no entity: refuse
    one that does (entity expansion, external entities) before any XML parser sees it."""
    tail = b""
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            window = (tail + block).upper()
            if b"<!DOCTYPE" in window or b"<!ENTITY" in window:
                raise InputError(f"{str(path)!r} declares XML entities or a document type, "
                                 "which a .vtu femnav wrote never does; refused unread "
                                 "(entity expansion or external entities)")
            tail = block[-16:]


def read_vtu(path: Path) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a ``.vtu`` written by :func:`write_paraview`, in the
    layout of the ``.npz`` file.

    Parameters
    ----------
    path : Path

    Returns
    -------
    arrays : dict of str to numpy.ndarray
        ``p (d, n_v)``, ``t (d+1, n_t)``, ``V (n_v,)``, ``theta (n_v,)``, ``sigma``,
        ``R``, ``G`` and ``facets_k``.
    meta : dict

    Raises
    ------
    FemnavError
        Not a readable femnav ``.vtu``.
    """
    import meshio

    _refuse_hostile_xml(path)
    try:
        m = meshio.read(path)
        meta = json.loads(bytes(np.asarray(m.field_data[VTU_META], np.uint8)).decode())
    except KeyError:
        raise FemnavError(f"{str(path)!r} has no femnav field data ({VTU_META}); it was not "
                          "written by femnav's field.save, or was re-saved by another "
                          "program") from None
    except (Exception, SystemExit) as exc:  # meshio calls sys.exit(1) on some broken files
        raise InputError(f"{str(path)!r} is not a readable femnav .vtu "
                         f"({type(exc).__name__}: {exc})") from None
    try:
        d = int(meta["dim"])
        cell, facet = {2: ("triangle", "line"), 3: ("tetra", "triangle")}[d]
        blocks = [(c.type, c.data, i) for i, c in enumerate(m.cells)]
        t = np.vstack([data for typ, data, _ in blocks if typ == cell])
        arrays = {"p": np.ascontiguousarray(m.points[:, :d].T), "t": np.ascontiguousarray(t.T),
                  "V": np.asarray(m.point_data["V"], float),
                  "theta": np.asarray(m.point_data["femnav_theta"], float)}
        if "femnav_rates" in m.point_data:
            arrays["rates"] = np.asarray(m.point_data["femnav_rates"], float).reshape(len(m.points), -1)
        for k in ("sigma", "R", "G"):
            if k in meta:
                arrays[k] = np.asarray(meta.pop(k), float)
        names = meta["names"]
        if not isinstance(names, list) or not all(
                isinstance(n, str) and n and n.isprintable() for n in names):
            raise ValueError(f"part names {names!r} are not printable strings")
        for k, name in enumerate(names):
            col = m.cell_data[part_array_name(name)]
            arrays[f"facets_{k}"] = np.ascontiguousarray(np.vstack(
                [data[np.asarray(col[i]) == 1] for typ, data, i in blocks if typ == facet]).T)
    except (KeyError, ValueError, TypeError) as exc:
        raise FemnavError(f"{str(path)!r}: its femnav field data is incomplete or edited "
                          f"({type(exc).__name__}: {exc})") from None
    return arrays, meta
