"""The closed-form P2 assembly equals scikit-fem's quadrature, on curved (isoparametric) meshes."""

import numpy as np
import pytest
from skfem import BilinearForm, asm

import femnav as fn
import femnav.geometry as g3
from femnav.fem import make_basis
from femnav.fem._assemble_p2 import _curved_cells, p2_diffusion_and_mass


def _quadrature(basis, S):
    d = len(S)

    @BilinearForm
    def diffusion(u, v, _):
        return 0.5 * sum(S[a, c] * u.grad[c] * v.grad[a] for a in range(d) for c in range(d))

    return asm(diffusion, basis), asm(BilinearForm(lambda u, v, _: u * v), basis)


@pytest.mark.parametrize("dim", [2, 3])
def test_p2_matrices_equal_quadrature(dim):
    if dim == 2:
        world = fn.World(fn.box((0, 0), (6, 4)), obstacles={"p": fn.disc((3, 2), 0.8)},
                         goals={"g": fn.disc((5.3, 3.3), 0.3)})
        wm, S = fn.mesh_world(world, 0.3), np.array([[1.5, 0.3], [0.3, 0.8]])
    else:
        world = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)),
                           obstacles={"o": g3.ball((0.8, 0.8, 0.8), 0.35)},
                           goals={"g": g3.ball((1.5, 1.5, 1.5), 0.3)})
        wm, S = fn.mesh_world3d(world, 0.35), np.array([[1.0, 0.2, 0], [0.2, 2.0, 0], [0, 0, 0.5]])
    basis = make_basis(wm, 2)
    assert 0 < len(_curved_cells(basis)) < basis.mesh.nelements  # both kinds of cell occur
    D0, M0 = _quadrature(basis, S)
    D, M = p2_diffusion_and_mass(basis, S, mass=True)
    assert abs(D - D0).max() <= 1e-12 * abs(D0).max()
    assert abs(M - M0).max() <= 1e-12 * abs(M0).max()
    D1, none = p2_diffusion_and_mass(basis, S, mass=False)
    assert none is None and abs(D1 - D0).max() <= 1e-12 * abs(D0).max()


@pytest.mark.parametrize("case", ["tri_curved", "tet_curved", "tet_straight"])
def test_lazy_basis_numbers_dofs_as_scikit_fem(case):
    import skfem

    from femnav.fem import LazyBasis

    if case == "tri_curved":
        world = fn.World(fn.box((0, 0), (6, 4)), obstacles={"p": fn.disc((3, 2), 0.8)},
                         goals={"g": fn.disc((5.3, 3.3), 0.3)})
        wm = fn.mesh_world(world, 0.5)
    elif case == "tet_curved":
        wm = fn.mesh_world3d(g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)),
                                        obstacles={"o": g3.ball((0.8, 0.8, 0.8), 0.35)},
                                        goals={"g": g3.ball((1.5, 1.5, 1.5), 0.3)}), 0.5)
    else:
        wm = fn.mesh_world3d(g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)),
                                        goals={"g": g3.box3((1.5, 1.5, 1.5), (1.9, 1.9, 1.9))}),
                             0.5)
    for order in (1, 2):
        lazy = make_basis(wm, order)
        assert isinstance(lazy, LazyBasis) and lazy._cb is None
        cb = skfem.CellBasis(lazy.mesh, lazy.elem, intorder=2)
        assert lazy.N == cb.N
        np.testing.assert_array_equal(lazy.element_dofs, cb.element_dofs)
        np.testing.assert_allclose(lazy.doflocs, cb.doflocs, rtol=0, atol=1e-14)
        assert lazy._cb is None  # nothing above built the quadrature basis


@pytest.mark.parametrize("case", ["tri_curved", "tet_curved"])
def test_lazy_facet_dofs_are_scikit_fem_get_dofs(case):
    import skfem

    if case == "tri_curved":
        world = fn.World(fn.box((0, 0), (6, 4)), obstacles={"p": fn.disc((3, 2), 0.8)},
                         goals={"g": fn.disc((5.3, 3.3), 0.3)})
        wm = fn.mesh_world(world, 0.5)
    else:
        wm = fn.mesh_world3d(g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)),
                                        obstacles={"o": g3.ball((0.8, 0.8, 0.8), 0.35)},
                                        goals={"g": g3.ball((1.5, 1.5, 1.5), 0.3)}), 0.5)
    for order in (1, 2):
        lazy = make_basis(wm, order)
        cb = skfem.CellBasis(lazy.mesh, lazy.elem, intorder=2)
        for name, facets in wm.mesh.boundaries.items():
            np.testing.assert_array_equal(lazy.facet_dofs(facets), cb.get_dofs(facets).all(),
                                          err_msg=f"{name} P{order}")
