"""Files a user may hand femnav — garbage, truncated, hostile — give a FemnavError naming
the file; none exits Python, inflates past a budget or writes what cannot be read back."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest

import femnav as fn
from femnav.errors import InputError


@pytest.fixture(scope="module")
def field():
    w = fn.World(domain=fn.box((0, 0), (3, 3)), obstacles={'a"<&b': fn.disc((1.5, 1.5), 0.4)},
                 goals={"g": fn.disc((2.5, 2.5), 0.3)})
    return fn.solve(fn.NavigationProblem(w, sigma=1.0, lam=1.0,
                                         costs={"g": 0.0, "obstacle": 5.0, "wall": 5.0}), 0.3)


def test_part_names_that_xml_escapes_round_trip(field, tmp_path):
    path = field.save(tmp_path / "f.vtu")
    back = fn.load_field(path)
    assert back.problem.world.part_names == field.problem.world.part_names
    x = np.array([[0.5, 0.5], [2.0, 1.0]])
    np.testing.assert_allclose(back.value(x), field.value(x), rtol=1e-12)


def _bad_vtus(tmp_path, good):
    data = good.read_bytes()
    yield "garbage", os.urandom(4000)
    yield "truncated", data[: len(data) // 3]
    yield "entity expansion", (b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
                               b'<!ENTITY lol2 "&lol;&lol;&lol;">]><VTKFile>&lol2;</VTKFile>')
    yield "external entity", (b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM '
                              b'"file:///etc/passwd">]><VTKFile>&e;</VTKFile>')
    yield "empty", b""


def test_no_vtu_exits_the_interpreter(field, tmp_path):
    good = field.save(tmp_path / "good.vtu")
    for name, content in _bad_vtus(tmp_path, good):
        p = tmp_path / f"bad_{name.replace(' ', '_')}.vtu"
        p.write_bytes(content)
        try:
            fn.load_field(p)
        except SystemExit:  # what meshio does on some broken files
            pytest.fail(f"{name}: load_field exited the interpreter")
        except fn.FemnavError as exc:
            assert isinstance(exc, ValueError) and str(p) in str(exc), (name, exc)
        else:
            pytest.fail(f"{name}: loaded")


def test_a_zip_bomb_is_refused_before_inflating(tmp_path):
    p = tmp_path / "bomb.npz"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("V.npy", b"\0" * (300 << 20))
    assert p.stat().st_size < 1 << 20  # under 1 MB on disk, 300 MiB inside
    with pytest.raises(InputError, match="inflate"):
        fn.load_field(p)


def test_a_real_field_file_is_well_inside_the_budget(field, tmp_path):
    from femnav.io._store import MAX_INFLATION

    p = field.save(tmp_path / "f.npz")
    with zipfile.ZipFile(p) as z:
        ratio = sum(i.file_size for i in z.infolist()) / p.stat().st_size
    assert ratio < MAX_INFLATION / 10, ratio


@pytest.mark.parametrize("bad", [None, 5, ["f.npz"]])
def test_save_to_no_file_name(field, bad):
    with pytest.raises(InputError, match="must be a file name"):
        field.save(bad)


def test_to_grid_budget_and_empty_bounds(field):
    with pytest.raises(InputError, match="GiB"):
        field.to_grid(1e-5)
    with pytest.raises(InputError, match="hold no point"):
        field.to_grid(0.1, bounds=[(100, 101), (100, 101)])
    g = field.to_grid(0.25)
    assert np.isfinite(g["V"]).any()
