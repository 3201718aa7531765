"""Plate-sinkage runs on the explicit FE engine (solver/fe/plate.py), on coarse meshes.

Checks: the sinkage path against its closed form, confined compression under a plate that
covers the column (p = M s / D), the quarter model against the full block (symmetry), the
plane-strain slab against a 3-D strip of the same width, the energy balance (plate work =
internal + kinetic + viscous + friction + penalty springs), load-unload-reload and a
three-mesh convergence of the 3-D quarter model (observed order, Richardson limit).
"""


import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe.contact import Motion, Plate, RigidBody, RigidContact, penetration
from solver.fe.explicit import ExplicitSettings, FEModel, run
from solver.fe.material import linear_elastic, wave_modulus
from solver.fe.mesh import box_mesh
from solver.fe.plate import energy_balance, plate_mesh, plate_sinkage, richardson, sinkage_path

ELASTIC = linear_elastic(E=50.5e6, nu=0.25, rho=1742.0)      # chapter-5 soil's elasticity (Table 5.7)
SMALL = dict(block=(0.4, 0.4, 0.2), h_coarse=0.04, fine_pad=0.02, progress=False)


def test_sinkage_path_follows_its_closed_form():
    p = sinkage_path([0.02, 0.01, 0.03], speed=0.05, ramp_time=0.01)
    ends = p.starts[1:]
    assert [p.sinkage(t) for t in ends] == pytest.approx([0.02, 0.01, 0.03], abs=1e-15)
    assert p.t_end == pytest.approx(0.02 / 0.05 + 0.01 / 0.05 + 0.02 / 0.05 + 3 * 0.01)
    t = np.linspace(0.0, p.t_end, 20001)
    v = np.array([p.velocity(x) for x in t])
    s = np.array([p.sinkage(x) for x in t])
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert integral == pytest.approx(s, abs=1e-8)                 # velocity = d sinkage / dt
    assert np.abs(v).max() == pytest.approx(0.05) and [p.velocity(x) for x in ends[:-1]] == pytest.approx([0, 0])
    with pytest.raises(KimaValueError, match="ramp_time"):
        sinkage_path([0.02, 0.019], speed=0.05, ramp_time=0.02)
    with pytest.raises(KimaValueError, match="profile"):
        sinkage_path([0.02, 0.02], speed=0.05)
    with pytest.raises(KimaValueError, match="speed"):
        sinkage_path([0.02], speed=float("nan"))


def test_confined_compression_under_a_covering_plate():
    # a soil column with roller sides pressed by a plate wider than it: p = M s / D, with s the
    # soil's sinkage (plate travel minus the penalty intrusion, which here is a quarter of it)
    D, w, s_end = 0.2, 0.05, 5e-4
    mesh = box_mesh(np.linspace(0, w, 2), np.linspace(0, w, 2), np.linspace(-D, 0, 5))
    model = FEModel(mesh, [ELASTIC])
    model.fix("zmin", "xyz")
    for face, d in (("xmin", "x"), ("xmax", "x"), ("ymin", "y"), ("ymax", "y")):
        model.roller(face, d)
    path = sinkage_path([s_end], speed=0.01, ramp_time=0.02)
    plate = RigidBody("plate", Plate(1.0, 1.0), (w / 2, w / 2, 0.0),
                      motion=Motion(displacement=lambda t: (0, 0, -path.sinkage(t), 0, 0, 0)))
    M = wave_modulus(ELASTIC.props)
    c = RigidContact.from_mesh([plate], mesh.X, mesh.conn, mesh.node_sets["zmax"], M)
    model.add_provider(c)
    res = run(model, ExplicitSettings(t_end=path.t_end, progress=False, history_interval=path.t_end / 50))
    soil_sink = s_end - plate.penetration
    assert plate.penetration == pytest.approx(0.25 * soil_sink, rel=0.02)   # k = M/h against M/D, h = D/4
    assert plate.force[2] / w ** 2 == pytest.approx(M * soil_sink / D, rel=0.01)
    assert np.mean(-res.u[mesh.node_sets["zmax"], 2]) == pytest.approx(soil_sink, rel=1e-3)
    bal = energy_balance(res.energies)
    assert bal["error"] < 0.01
    assert bal["external_work"] == pytest.approx(0.5 * plate.force[2] * s_end, rel=0.02)


@pytest.fixture(scope="module")
def slab_and_strip():
    kw = dict(width=0.1, sinkage=0.004, speed=0.2, h_fine=0.02, **SMALL)
    return plate_sinkage(kind="slab", **kw), plate_sinkage(kind="strip", strip_layers=3, **kw)


def test_slab_matches_a_3d_strip_and_balances_energy(slab_and_strip):
    slab, strip = slab_and_strip
    for s in (0.001, 0.002, 0.0035):
        assert strip.pressure_at(s) == pytest.approx(slab.pressure_at(s), rel=0.05)
    for r in (slab, strip):
        assert r.balance["error"] < 0.02
        parts = r.balance["parts"]
        assert parts["plastic"] > 0.2 * r.balance["external_work"]          # the cap soil yields
        assert r.fe.mass_scaled is False and r.mass_scaled is False
    assert slab.sinkage_m[-1] == pytest.approx(0.004 - slab.fe.history["plate_penetration_m"][-1])


def test_quarter_model_equals_the_full_block():
    kw = dict(soil=ELASTIC, width=0.1, length=0.28, sinkage=0.002, speed=0.1, h_fine=0.04, kind="3d",
              block=(0.5, 0.4, 0.2), h_coarse=0.05, fine_pad=0.02, progress=False)
    q = plate_sinkage(quarter=True, **kw)
    f = plate_sinkage(quarter=False, **kw)
    assert f.n_elements == 4 * q.n_elements
    assert q.pressure_Pa[-1] == pytest.approx(f.pressure_Pa[-1], rel=0.01)
    assert q.force_N[-1] == pytest.approx(f.force_N[-1], rel=0.01)
    # the full model's plate feels no moment about its centre (symmetric load)
    Mx, My = f.fe.history["plate_M_x_Nm"][-1], f.fe.history["plate_M_y_Nm"][-1]
    assert max(abs(Mx), abs(My)) < 1e-6 * f.force_N[-1] * 0.28


def test_load_unload_reload(tmp_path):
    kw = dict(width=0.1, speed=0.1, h_fine=0.02, kind="slab", profile=[0.004, 0.002, 0.005], ramp_time=0.002,
              **SMALL)
    r = plate_sinkage(out=tmp_path, name="lur", **kw)
    s, p = r.travel_m, r.pressure_Pa
    # energy balance of the whole loop (the 2 %; 2.15 % with a sharp plate edge,
    # whose edge nodes slid off the plate with their penalty-spring energy)
    assert r.balance["error"] < 0.02
    k_max = int(np.argmax(s[: len(s) // 2 + 10]))
    assert s[k_max] == pytest.approx(0.004)
    # loading slope at the end of loading against the unloading slope just after it
    load = np.polyfit(s[k_max - 6:k_max - 2], p[k_max - 6:k_max - 2], 1)[0]
    unl = np.flatnonzero((s < s[k_max] - 2e-4) & (np.arange(s.size) > k_max))[:4]
    unload = np.polyfit(s[unl], p[unl], 1)[0]
    assert unload > 2.0 * load                         # elastic unloading of a yielded soil
    # the yielded soil keeps a permanent sinkage: the plate leaves it before travelling back
    # to 2 mm, and on reloading it meets the soil again only above 2 mm
    k_min = k_max + int(np.argmin(s[k_max:]))
    assert s[k_min] == pytest.approx(0.002, abs=1e-6)
    lift = k_max + int(np.flatnonzero(p[k_max:k_min + 1] == 0.0)[0])
    assert 0.0025 < s[lift] < 0.0038
    assert p[k_min] == 0.0
    back = k_min + int(np.flatnonzero(p[k_min:] > 0.0)[0])
    assert 0.0025 < s[back] < 0.004
    assert p[-1] > np.interp(0.004, s[k_min:], p[k_min:]) > 0.5 * p[k_max]   # loading goes on
    # an elastic soil retraces its curve
    e = plate_sinkage(soil=ELASTIC, **kw)
    lo = e.pressure_at(0.003)
    k_re = np.flatnonzero(np.diff(e.travel_m) > 0)
    k_re = k_re[k_re > np.argmin(e.travel_m[k_max:]) + k_max]
    re = np.interp(0.003, e.travel_m[k_re], e.pressure_Pa[k_re])
    assert re == pytest.approx(np.interp(0.003, e.travel_m[: k_max + 1], e.pressure_Pa[: k_max + 1]), rel=0.03)
    assert lo > 0
    # files
    assert r.files["pressure_sinkage_png"].is_file() and r.files["history"].is_file()
    head = r.files["pressure_sinkage_csv"].read_text().splitlines()[0]
    assert head == "time_s,sinkage_m,plate_travel_m,pressure_Pa,force_N"


def test_plate_mesh_edge_on_nodes():
    mesh, (ax, by) = plate_mesh("3d", width=0.1, length=0.28, h_fine=0.015, h_coarse=0.05, edge="node")
    xs, ys = np.unique(mesh.X[:, 0]), np.unique(mesh.X[:, 1])
    assert (ax, by) == (0.14, 0.05)
    assert np.any(np.isclose(xs, 0.14, atol=1e-15)) and np.any(np.isclose(ys, 0.05, atol=1e-15))
    assert np.diff(xs[xs <= 0.14]).max() <= 0.015 and xs.max() == pytest.approx(0.5)
    assert mesh.X[:, 2].min() == pytest.approx(-0.5) and mesh.X[:, 2].max() == 0.0


@pytest.mark.parametrize("quarter", [True, False])
def test_plate_mesh_edge_between_node_rows_tiles_the_plate(quarter):
    """edge='between' (the default): no node row on a plate edge, the two rows around it at
    +-h/2, and the surface nodes' tributary strips (half an element each side of a node)
    inside the plate add up to the plate exactly, in x and in y."""
    mesh, (ax, by) = plate_mesh("3d", width=0.1, length=0.28, h_fine=0.015, h_coarse=0.05, quarter=quarter)
    top = mesh.X[:, 2] == 0.0
    for i, e in ((0, ax), (1, by)):
        c = np.unique(mesh.X[top, i])
        assert np.min(np.abs(np.abs(c) - e)) > 1e-4                 # no row on the edge
        lo, hi = c[c < e].max(), c[c > e].min()
        assert e - lo == pytest.approx(hi - e, rel=1e-9) and hi - lo <= 0.015 + 1e-12
        # tributary strip of each node row: halfway to its neighbours (clipped at the mesh ends)
        mid = np.concatenate([[c[0]], 0.5 * (c[1:] + c[:-1]), [c[-1]]])
        trib = np.diff(mid)
        inside = np.abs(c) < e
        assert trib[inside].sum() == pytest.approx(e if quarter else 2 * e, rel=1e-12)
    with pytest.raises(KimaValueError, match="edge"):
        plate_mesh("3d", edge="middle")


def test_subdivided_mesh_is_a_constant_ratio_refinement():
    """subdivide=2 splits every edge in two: 8x the elements, the same nodes plus midpoints."""
    kw = dict(width=0.1, length=0.28, block=(0.45, 0.35, 0.2), h_fine=0.05, h_coarse=0.1)
    m1, half = plate_mesh("3d", edge="node", **kw)
    m2, half2 = plate_mesh("3d", subdivide=2, edge="node", **kw)
    assert m2.n_elements == 8 * m1.n_elements and half2 == half
    for i in range(3):
        a1, a2 = np.unique(m1.X[:, i]), np.unique(m2.X[:, i])
        assert np.allclose(a2[::2], a1, atol=1e-15)
        assert np.allclose(a2[1::2], 0.5 * (a1[1:] + a1[:-1]), atol=1e-15)
    assert m2.volumes().sum() == pytest.approx(m1.volumes().sum(), rel=1e-12)
    with pytest.raises(KimaValueError, match="subdivide"):
        plate_mesh("3d", subdivide=1.5, **kw)
    # an even split would put a node row on an edge that lies between rows; an odd one keeps it midway
    with pytest.raises(KimaValueError, match="subdivide"):
        plate_mesh("3d", subdivide=2, **kw)
    m3, (ax, by) = plate_mesh("3d", subdivide=3, **kw)
    ys = np.unique(m3.X[:, 1])
    lo, hi = ys[ys < by].max(), ys[ys > by].min()
    assert by - lo == pytest.approx(hi - by, rel=1e-9)


def test_richardson_recovers_a_known_order_and_refuses_oscillation():
    r = richardson([5.0 + 8.0, 5.0 + 8.0 / 2 ** 1.3, 5.0 + 8.0 / 4 ** 1.3], 2.0)
    assert r["order"] == pytest.approx(1.3, rel=1e-12) and r["limit"] == pytest.approx(5.0, rel=1e-12)
    bad = richardson([1.0, 2.0, 1.5], 2.0)
    assert not bad["monotone"] and np.isnan(bad["order"]) and np.isnan(bad["limit"])


def test_3d_plate_three_mesh_convergence():
    """The 3-D quarter model on three meshes of ratio 2 (h = 50, 25, 12.5 mm under the plate,
    each mesh the previous one with every element split into 8): the plate force converges
    monotonically at an observed order in a plausible band, the fine mesh is the closest to
    the Richardson limit, and every run balances its energy. (The full study on the seed
    block, 20 mm: bench/bench_fe_plate.py --study3d, numbers in docs/fe.md.)"""
    kw = dict(kind="3d", width=0.1, length=0.28, sinkage=0.004, speed=0.1, h_fine=0.05, h_coarse=0.1,
              block=(0.45, 0.35, 0.2), progress=False, edge="node")
    runs = [plate_sinkage(subdivide=k, **kw) for k in (1, 2, 4)]
    for r in runs:
        assert r.travel_m[-1] == pytest.approx(0.004, rel=1e-9)
        assert r.balance["error"] < 0.01
    c = richardson([r.force_N[-1] for r in runs], 2.0)
    assert c["monotone"], c
    assert 0.3 < c["order"] < 2.5, c
    e = np.abs(c["errors"])
    assert e[2] < e[1] < e[0], c
    # the same from the pressure at a fixed soil sinkage (the penalty intrusion subtracted)
    cp = richardson([r.pressure_at(0.0035) for r in runs], 2.0)
    assert cp["monotone"] and 0.3 < cp["order"] < 2.5, cp


def test_plate_edge_rim_keeps_the_edge_nodes():
    """A coarse 3-D quarter model (one 50 mm element across the half width): with a sharp
    plate edge the edge rows slide off the plate and the pressure collapses; with the edge
    rim (half an element) the loading curve rises monotonically and balances its energy."""
    kw = dict(width=0.1, length=0.28, sinkage=0.02, speed=0.1, h_fine=0.05, h_coarse=0.1, progress=False,
              edge="node")
    sharp = plate_sinkage(edge_rim=0.0, **kw)
    rim = plate_sinkage(**kw)
    assert rim.params["edge_rim"] == pytest.approx(0.025)
    drop = lambda p: float(np.max(np.maximum.accumulate(p) - p) / np.max(p))   # noqa: E731
    assert drop(sharp.pressure_Pa) > 0.5
    assert drop(rim.pressure_Pa) < 0.01
    assert rim.balance["error"] < 0.01


def test_a_node_beside_a_sunk_plate_leaves_through_the_side_face():
    """The deep-plate blow-up: soil beside a sunk plate stands above its face; a node of it that
    creeps into the plate's footprint (or its edge rim) was caught by the face and pushed down
    through the whole plate (penetration = its height above the face, tens of mm: the penalty
    force shot it down and the run gained energy). The plate is a block: the node leaves through
    the nearest face, here the side face, by the small distance it crept in."""
    a, b, rim, t = 0.14, 0.05, 0.005, 0.15
    plate = Plate(2 * a, 2 * b, thickness=t, rim=rim).record()
    # 27 mm above the face, 1 mm inside the edge / 2 mm into the rim: out through the side
    assert penetration(plate, 0.139, 0.0, 0.027) == pytest.approx((0.006, 1.0, 0.0, 0.0))
    assert penetration(plate, -0.143, 0.0, 0.027) == pytest.approx((0.002, -1.0, 0.0, 0.0))
    assert penetration(plate, 0.0, 0.054, 0.027) == pytest.approx((0.001, 0.0, 1.0, 0.0))
    assert penetration(plate, 0.0, 0.0, t - 0.001) == pytest.approx((0.001, 0.0, 0.0, 1.0))   # the top
    # less than the rim above the face: the face (with the rim's fade) as before
    assert penetration(plate, 0.1, 0.0, 0.003) == (0.003, 0.0, 0.0, -1.0)
    assert penetration(plate, 0.142, 0.0, 0.004) == pytest.approx((0.004 * 0.6, 0.0, 0.0, -1.0))
    assert penetration(plate, 0.1451, 0.0, 0.003)[0] <= 0.0                                   # beyond the rim
    # a sharp edge (rim 0): a node at the face level on the edge still leaves through the face
    sharp = Plate(2 * a, 2 * b, thickness=0.05, rim=0.0).record()
    assert penetration(sharp, a, 0.0, 0.0003) == (0.0003, 0.0, 0.0, -1.0)
    assert penetration(sharp, a - 0.001, 0.0, 0.027) == pytest.approx((0.001, 1.0, 0.0, 0.0))
    # the depth is continuous across the rim's end and across the change of exit face
    z = 0.027
    xs = np.linspace(0.10, a + rim + 1e-4, 2001)
    d = np.array([max(penetration(plate, x, 0.0, z)[0], 0.0) for x in xs])
    assert np.max(np.abs(np.diff(d))) < 2.0 * (xs[1] - xs[0]) * max(1.0, z / rim)


def test_deep_plate_on_the_capped_dilatancy_soil_does_not_blow_up():
    """The deep-plate failure at small cost: a 280 mm strip (plane-strain slab, 20 mm elements, a
    small block) on the shipped capped-dilatancy test-field soil pushed to 60 mm (three elements).
    The soil beside the plate heaves above the plate's face; with the plate body catching such a
    node through its face (before the fix) the node was shot down, the pressure collapsed to
    ~2 % of its peak at 35-40 mm and the energy balance missed 11.5 %. Now the side face holds it:
    the run balances and the pressure never collapses while the plate moves at full speed."""
    from solver._io import DATA_DIR
    from solver.fe.soilfile import load_fe_soil

    fes = load_fe_soil(DATA_DIR / "fe" / "test_field_soil.toml")
    r = plate_sinkage(fes, width=0.28, length=0.28, speed=0.2, profile=[0.06], kind="slab", h_fine=0.02,
                      h_coarse=0.08, block=(0.6, 0.6, 0.3), gravity=True, progress=False)
    assert r.params["plate_thickness"] == pytest.approx(0.09)        # 1.5 x the deepest target
    assert r.balance["error"] < 1e-3
    full = r.travel_m < 0.06 - 0.2 * r.params["ramp_time"]         # before the stopping ramp
    p = r.pressure_Pa[full]
    assert float(np.max(np.maximum.accumulate(p) - p) / np.max(p)) < 0.25
    assert r.travel_m.max() == pytest.approx(0.06, rel=1e-6)


def test_edge_between_node_rows_converges_closer_to_the_common_limit():
    """The same 3-D quarter model on three meshes (h = 50, 25, 12.5 mm nominal under the plate,
    each built from its sizes, both placements alike) with the plate edge on a node row and
    midway between two rows: both families converge monotonically to limits that agree
    (the placement is a discretisation choice, not physics), and on every mesh the 'between'
    pressure is nearer to the common limit than the 'node' pressure (the node rows' strips
    reach h/2 beyond the edge: a footprint too large by O(h)). Elastic-plastic test-field
    soil, gravity, the tests' small block, 4 mm. (Seed block, 20 mm: bench/bench_fe_plate.py
    --edge-study, numbers in docs/fe.md.)"""
    from solver.fe.calibrate import SHIPPED_SOILS_FE
    from solver.fe.fit import richardson as rich
    from solver.fe.soilfile import load_fe_soil
    fes = load_fe_soil(SHIPPED_SOILS_FE["test_field"])
    kw = dict(kind="3d", width=0.1, length=0.28, sinkage=0.004, speed=0.2, block=(0.45, 0.35, 0.2), gravity=True,
              progress=False)
    fam = {}
    for edge in ("node", "between"):
        runs = [plate_sinkage(fes, h_fine=h, h_coarse=2 * h, edge=edge, **kw) for h in (0.05, 0.025, 0.0125)]
        for r in runs:
            assert r.balance["error"] < 0.01 and r.params["edge"] == edge
        h = [float(np.sqrt(np.prod(r.params["spacing"]))) for r in runs]
        p = [r.pressure_at(0.0035) for r in runs]
        fam[edge] = (p, rich(h, p))
    for edge, (p, rr) in fam.items():
        assert rr["monotone"] and p[0] > p[1] > p[2], (edge, p)       # from above, as the footprint says
        assert 0.3 < rr["order"] < 2.5, (edge, rr)
    q_node, q_betw = fam["node"][1]["q0"], fam["between"][1]["q0"]
    assert abs(q_node - q_betw) < 0.15 * q_betw, (q_node, q_betw)
    q = 0.5 * (q_node + q_betw)
    for pn, pb in zip(fam["node"][0], fam["between"][0]):
        assert abs(pb - q) < abs(pn - q), (pn, pb, q)


def test_bad_input_is_refused_before_the_run():
    with pytest.raises(KimaValueError, match="kind"):
        plate_sinkage(kind="2d")
    with pytest.raises(KimaValueError, match="width"):
        plate_sinkage(width=float("nan"))
    with pytest.raises(KimaValueError, match="h_coarse"):
        plate_sinkage(h_fine=0.02, h_coarse=0.01)
    with pytest.raises(KimaValueError, match="sinkage"):
        plate_sinkage(sinkage=0.3)
    with pytest.raises(KimaValueError, match="soil"):
        plate_sinkage(soil=42)
    with pytest.raises(KimaValueError, match="penalty_factor"):
        plate_sinkage(soil=ELASTIC, penalty_factor=5.0, h_fine=0.05, h_coarse=0.1)
    with pytest.raises(KimaValueError, match="block"):
        plate_sinkage(width=0.5, block=(1.0, 0.4, 0.5))
