"""numba's disk cache checks only a kernel's own source file, so a kernel that inlines
another module's kernel kept its old machine code after that module changed (found when
a change to the compiled P1 pass did not reach the one-point call of an existing
checkout). :func:`femnav._compat.drop_stale_caches` drops femnav's cache files whenever
a source file that makes kernels changed since its last run (and only then)."""

import os

from femnav._compat import drop_stale_caches


def tree(tmp_path):
    pkg = tmp_path / "femnav"
    (pkg / "fem" / "__pycache__").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "fem" / "_a.py").write_text("@jit\ndef k(): return j()\n")
    (pkg / "fem" / "_b.py").write_text("@jit\ndef j(): return 2\n")
    (pkg / "fem" / "_c.py").write_text("z = 3  # no kernels\n")
    return pkg


def caches(pkg):
    for name in ("_a.k-1.py311.nbi", "_a.k-1.py311.1.nbc", "_b.j-3.py311.nbi"):
        (pkg / "fem" / "__pycache__" / name).write_bytes(b"x")
    return sorted(p.name for p in pkg.rglob("*.nb?"))


def test_caches_go_when_a_kernel_source_changes(tmp_path):
    pkg = tree(tmp_path)
    assert drop_stale_caches(pkg) == 0  # the first run: no caches yet, stamps the sources
    assert len(caches(pkg)) == 3
    assert drop_stale_caches(pkg) == 0  # nothing changed: the caches stay
    assert len(list(pkg.rglob("*.nb?"))) == 3
    b = pkg / "fem" / "_b.py"
    c = pkg / "fem" / "_c.py"
    c.write_text("z = 4  # no kernels, changed\n")  # compiled code cannot depend on it
    assert drop_stale_caches(pkg) == 0 and len(list(pkg.rglob("*.nb?"))) == 3
    b.write_text("@jit\ndef j(): return 3\n")  # a kernel the others inline changes
    st = b.stat()
    os.utime(b, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert drop_stale_caches(pkg) == 3 and not list(pkg.rglob("*.nb?"))


def test_a_shared_cache_dir_keeps_other_packages(tmp_path):
    pkg = tree(tmp_path / "src")
    root = tmp_path / "numba"
    mine = root / "src" / "femnav" / "fem"
    other = root / "site" / "otherpkg"
    mine.mkdir(parents=True)
    other.mkdir(parents=True)
    drop_stale_caches(pkg, root)
    (mine / "_a.k-1.py311.nbi").write_bytes(b"x")
    (other / "m.f-1.py311.nbi").write_bytes(b"x")
    (pkg / "fem" / "_a.py").write_text("@jit\ndef k(): return 5  # changed\n")
    assert drop_stale_caches(pkg, root) == 1
    assert (other / "m.f-1.py311.nbi").exists() and not (mine / "_a.k-1.py311.nbi").exists()
