"""Structured graded hex meshes (solver.fe.mesh): sizes, sets, bad input."""

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe import box_mesh, graded_axis, hex_volumes, plane_strain_slab, soil_block
from solver.fe.mesh import Mesh


def test_graded_axis_fine_zone_and_growth():
    xs = graded_axis(-0.5, 0.5, 0.005, 0.01, fine=(-0.1, 0.1), growth=1.2)
    h = np.diff(xs)
    assert xs[0] == -0.5 and xs[-1] == 0.5
    inside = (xs[:-1] >= -0.1 - 1e-12) & (xs[1:] <= 0.1 + 1e-12)
    assert np.allclose(h[inside], 0.005)
    assert h.max() <= 0.01 * 1.05          # coarse size, last step scaled to fit
    assert np.all(h[1:] / h[:-1] <= 1.2 * 1.05) and np.all(h[:-1] / h[1:] <= 1.2 * 1.05)


def test_soil_block_seed_sizes_sets_and_volume():
    m = soil_block(0.4, 0.2, 0.15, 0.005, 0.01, fine_x=(-0.05, 0.05), fine_y=(-0.1, -0.05),
                   fine_depth=0.05)
    assert np.isclose(m.volumes().sum(), 0.4 * 0.2 * 0.15, rtol=1e-12)
    assert np.allclose(m.X[m.node_sets["zmax"], 2], 0.0)
    assert np.allclose(m.X[m.node_sets["zmin"], 2], -0.15)
    for name, axis, val in (("xmin", 0, -0.2), ("xmax", 0, 0.2), ("ymin", 1, -0.1),
                            ("ymax", 1, 0.1)):
        assert np.allclose(m.X[m.node_sets[name], axis], val)
    # elements under the contact zone are 5 mm cubes
    e = m.elements_in_box((-0.05, -0.1, -0.05), (0.05, -0.05, 0.0))
    assert e.size == 20 * 10 * 10
    assert np.allclose(m.volumes()[e], 0.005 ** 3)


def test_volume_closed_form_on_a_sheared_brick():
    # a parallelepiped: volume = |det| of its edge vectors
    m = box_mesh([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    A = np.array([[2.0, 0.3, 0.1], [0.2, 1.5, -0.4], [0.0, 0.25, 0.8]])
    X = m.X @ A.T
    assert np.isclose(hex_volumes(X, m.conn)[0], abs(np.linalg.det(A)), rtol=1e-13)


def test_plane_strain_slab_is_one_layer():
    m = plane_strain_slab(np.linspace(0, 0.1, 11), np.linspace(-0.05, 0, 6))
    assert m.plane_strain
    assert np.unique(m.X[:, 1]).size == 2 and m.n_elements == 50
    assert np.isclose(np.ptp(m.X[:, 1]), 0.01)


@pytest.mark.parametrize("kw, field", [
    (dict(h_fine=0.0), "h_fine"), (dict(h_fine=float("nan")), "h_fine"),
    (dict(h_coarse=0.001), "h_coarse"), (dict(growth=0.9), "growth"),
    (dict(fine=(-1.0, 0.0)), "fine"), (dict(b=-1.0), "b")])
def test_graded_axis_refuses_bad_sizes(kw, field):
    args = dict(a=0.0, b=1.0, h_fine=0.005, h_coarse=0.01)
    args.update(kw)
    with pytest.raises(KimaValueError) as ei:
        graded_axis(**args)
    assert ei.value.field == field


def test_mesh_refuses_inverted_elements_and_bad_input():
    m = box_mesh([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    flipped = m.conn[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    with pytest.raises(KimaValueError, match="element 0 has volume"):
        Mesh(m.X, flipped)
    X = m.X.copy()
    X[3, 1] = np.nan
    with pytest.raises(KimaValueError, match="node 3"):
        Mesh(X, m.conn)
    with pytest.raises(KimaValueError, match="depth"):
        soil_block(1.0, 1.0, -0.3)
    with pytest.raises(KimaValueError, match="increase"):
        box_mesh([0.0, 1.0], [0.0, 0.0], [0.0, 1.0])
    with pytest.raises(KimaValueError, match="MAX_ELEMENTS"):
        box_mesh(np.arange(2001.0), np.arange(2001.0), np.arange(3.0))
