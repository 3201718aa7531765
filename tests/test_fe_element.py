"""The one-point hexahedron (solver.fe.element): B matrix, patch test, objectivity, hourglass."""

import math

import numpy as np
import pytest

from solver.fe import ExplicitSettings, FEModel, box_mesh, linear_elastic, run
from solver.fe import element as el
from solver.fe.mesh import Mesh

E, NU, RHO = 10e6, 0.3, 1500.0
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
G = E / (2 * (1 + NU))
M_WAVE = LAM + 2 * G


def _distorted_mesh(n=3, amp=0.2, seed=0):
    h = 1.0 / n
    m = box_mesh(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    X = m.X.copy()
    interior = np.all((X > 1e-9) & (X < 1 - 1e-9), axis=1)
    X[interior] += np.random.default_rng(seed).uniform(-amp * h, amp * h, (interior.sum(), 3))
    return Mesh(X, m.conn, node_sets=m.node_sets), interior


def _hooke(deps):
    tr = deps[0] + deps[1] + deps[2]
    s = 2 * G * np.asarray(deps, float)
    s[:3] += LAM * tr
    return s


def test_b_matrix_is_the_volume_average_gradient():
    """b_I = (1/V) dV/dx_I equals (1/V) int grad N_I dV by 2x2x2 Gauss (exact) on a skew hex."""
    rng = np.random.default_rng(3)
    corners = np.column_stack([el._XI, el._ETA, el._ZETA]) * 0.5
    X = corners + rng.normal(0.0, 0.08, (8, 3))
    a, g, b = np.zeros((8, 3)), np.zeros((7, 3)), np.zeros((8, 3))
    V = el.hex_gradient(X, a, g, b)
    gp = np.array([-1.0, 1.0]) / math.sqrt(3.0)
    Vq, Bq = 0.0, np.zeros((8, 3))
    for x in gp:
        for y in gp:
            for z in gp:
                dN = np.column_stack([el._XI * (1 + el._ETA * y) * (1 + el._ZETA * z),
                                      el._ETA * (1 + el._XI * x) * (1 + el._ZETA * z),
                                      el._ZETA * (1 + el._XI * x) * (1 + el._ETA * y)]) / 8
                J = X.T @ dN
                Vq += np.linalg.det(J)
                Bq += dN @ np.linalg.inv(J) * np.linalg.det(J)
    assert V == pytest.approx(Vq, rel=1e-13)
    assert np.abs(b - Bq / Vq).max() < 1e-12 * np.abs(b).max()
    # linear completeness: sum_I b_I = 0, sum_I x_I (x) b_I = I
    assert np.abs(b.sum(axis=0)).max() < 1e-13
    assert np.allclose(X.T @ b, np.eye(3), atol=1e-13)


def test_static_patch_test_distorted_mesh():
    """A uniform stress gives zero force on every interior node and the face tractions."""
    mesh, interior = _distorted_mesh()
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    sig0 = np.array([1.0e5, -2.0e4, 3.0e4, 1.5e4, -7.0e3, 9.0e3])
    model.initial_stress(sig0)
    from solver.fe.explicit import _Engine
    eng = _Engine(model, ExplicitSettings(t_end=1.0))
    eng.element_pass(0.0, update=False)
    f = eng.fint
    assert np.abs(f[interior]).max() < 1e-9 * 1e5
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * 1e5
    S = np.array([[sig0[0], sig0[3], sig0[5]], [sig0[3], sig0[1], sig0[4]],
                  [sig0[5], sig0[4], sig0[2]]])
    # the flat xmax face (unperturbed nodes, 3 x 3 elements of area 1/9): each of its four
    # face-interior nodes carries -sig . n (1/9) of the traction, n = e_x
    on = np.zeros(mesh.n_nodes, bool)
    on[mesh.node_sets["xmax"]] = True
    edge = on & ~np.all((mesh.X[:, 1:] > 1e-9) & (mesh.X[:, 1:] < 1 - 1e-9), axis=1)
    f_int_face = f[on & ~edge].sum(axis=0)
    assert np.allclose(f_int_face, -S[:, 0] * 4.0 / 9.0, rtol=1e-9, atol=1e-9 * 1e5)


def test_dynamic_patch_test_constant_strain_reproduced_exactly():
    """A linear velocity field on the boundary gives the same stress in every distorted element,
    equal to an independent integration of the homogeneous deformation."""
    mesh, interior = _distorted_mesh()
    L0 = np.array([[2.0, 0.5, -0.3], [0.5, -1.0, 0.8], [-0.3, 0.8, 0.5]])   # symmetric [1/s]
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    bnd = np.flatnonzero(~interior)
    model.prescribe_velocity(bnd, "xyz", lambda t, dt, x: (mesh.X[bnd] @ L0.T), field=True)
    model.initial_velocity(mesh.X @ L0.T)
    dt, nstep = 2e-5, 100
    st = ExplicitSettings(t_end=dt * nstep, dt_max=dt, bulk_linear=0.0, bulk_quadratic=0.0,
                          progress=False)
    r = run(model, st)
    assert r.n_steps == nstep
    spread = np.abs(r.sig - r.sig.mean(axis=0)).max()
    # independent path: x = (I + t L0) X, G_n = dt L0 (I + t_{n+1/2} L0)^-1 (symmetric: no spin)
    sig = np.zeros(6)
    for n in range(nstep):
        Gn = dt * L0 @ np.linalg.inv(np.eye(3) + (n + 0.5) * dt * L0)
        sig += _hooke([Gn[0, 0], Gn[1, 1], Gn[2, 2], Gn[0, 1], Gn[1, 2], Gn[2, 0]])
    assert spread < 1e-9 * np.abs(sig).max()
    assert np.allclose(r.sig[0], sig, rtol=1e-9, atol=1e-9 * np.abs(sig).max())
    x_exact = mesh.X + nstep * dt * mesh.X @ L0.T
    assert np.abs(mesh.X + r.u - x_exact)[interior].max() < 1e-12
    assert r.energies["hourglass"] < 1e-12 * r.energies["internal"]


@pytest.mark.parametrize("axis", [(0.0, 0.0, 1.0), (1.0, 2.0, -0.5)])
def test_rigid_rotation_leaves_the_stress_unchanged(axis):
    """Rotating a pre-stressed block by 90 degrees: the stress co-rotates exactly (objectivity)."""
    mesh = box_mesh(np.linspace(-0.5, 0.5, 3), np.linspace(-0.5, 0.5, 3),
                    np.linspace(-0.5, 0.5, 3))
    n = np.asarray(axis) / np.linalg.norm(axis)
    nstep = 60
    dth = 0.5 * math.pi / nstep
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    Rstep = np.eye(3) + math.sin(dth) * K + (1 - math.cos(dth)) * K @ K
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    sig0 = np.array([-3.0e4, 1.0e4, -5.0e4, 2.0e4, -1.0e4, 4.0e3])
    model.initial_stress(sig0)
    # each step moves every node exactly by the rotation increment: v = (R - I) x_n / dt
    model.prescribe_velocity("all", "xyz", lambda t, dt, x: x @ (Rstep - np.eye(3)).T / dt,
                             field=True)
    dt = 1e-5
    r = run(model, ExplicitSettings(t_end=nstep * dt, dt_max=dt, progress=False))
    assert r.n_steps == nstep
    Rt = np.linalg.matrix_power(Rstep, nstep)
    S0 = np.array([[sig0[0], sig0[3], sig0[5]], [sig0[3], sig0[1], sig0[4]],
                   [sig0[5], sig0[4], sig0[2]]])
    for s in r.sig:
        S = np.array([[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]])
        assert np.abs(Rt.T @ S @ Rt - S0).max() < 1e-8 * np.abs(sig0).max()
    # and the stress did rotate (it is not simply left alone)
    S_end = Rt @ S0 @ Rt.T
    assert np.abs(S_end - S0).max() > 0.1 * np.abs(sig0).max()


def _hourglass_run(cs, cv, t_end, hist, dt_max=float("inf"), tangent=None, material=None, sig0=None):
    mesh = box_mesh([0.0, 0.1], [0.0, 0.1], [0.0, 0.1])
    model = FEModel(mesh, [material or linear_elastic(E, NU, RHO)])
    if sig0 is not None:
        model.initial_stress(sig0)
    gam = el.GAMMA[6]                        # xi eta pattern, x-velocity
    v = np.zeros((8, 3))
    v[mesh.conn[0], 0] = 1e-3 * gam         # node order of the element
    model.initial_velocity(v)
    st = ExplicitSettings(t_end=t_end, hourglass_stiffness=cs, hourglass_viscous=cv,
                          bulk_linear=0.0, bulk_quadratic=0.0, history_interval=hist,
                          dt_max=dt_max, progress=False, hourglass_tangent=tangent)
    return run(model, st)


def test_hourglass_mode_uncontrolled_is_zero_energy():
    r = _hourglass_run(0.0, 0.0, 2e-3, 1e-4)
    ke = r.history["kinetic_J"]
    assert np.allclose(ke, ke[0], rtol=1e-6)          # nothing resists the mode
    assert np.abs(r.sig).max() < 1e-6 * E * 1e-3      # and it has no stress


@pytest.mark.parametrize("soil,tangent", [(False, None), (True, None), (True, 0.1)])
def test_hourglass_stiffness_mode_frequency_closed_form(soil, tangent):
    """The controlled xi-eta mode of a cube oscillates at omega^2 = 1.5 c_s M / (rho h^2); a soil
    (MDPC) element keeps it with the tangent-scaled stiffness (a pure hourglass mode strains
    nothing at the centre: the ratio is 1)."""
    from solver.fe import load_fe_soil
    cs, h = 0.05, 0.1
    mat, Mw, rho = None, M_WAVE, RHO
    if soil:
        mat = load_fe_soil("test_field_soil_fitted.toml").material()
        Mw, rho = mat.wave_modulus, mat.rho
    omega = math.sqrt(1.5 * cs * Mw / (rho * h * h))
    quarter = 0.5 * math.pi / omega                     # first zero of the velocity
    r = _hourglass_run(cs, 0.0, 1.5 * quarter, quarter / 200, dt_max=quarter / 100, tangent=tangent,
                       material=mat)
    if soil:
        assert np.all(r.state[:, 2] == 0)               # every return-mapping branch elastic
    t, ke = r.history["time_s"], r.history["kinetic_J"]
    i = int(np.argmin(ke))
    assert t[i] == pytest.approx(quarter, rel=0.02)
    assert ke[i] < 1e-3 * ke[0]
    he = r.history["hourglass_J"]
    assert he[i] == pytest.approx(ke[0], rel=0.02)      # all kinetic energy in the mode spring
    assert r.energies["balance_error"] < 1e-3


def test_tangent_ratio_is_the_step_work_over_the_elastic_trial_work():
    """The tangent-scaled hourglass factor against hand values: an elastic increment gives 1, a
    perfectly plastic one (no stress change) the floor, half the elastic volumetric stress
    change 1/2, a negative work the floor, no strain 1."""
    from solver.fe.material import PROP_BULK, PROP_SHEAR, linear_elastic as le
    mat = le(E, NU, RHO)
    props = mat.props
    K, Gm = props[PROP_BULK], props[PROP_SHEAR]
    assert K == pytest.approx(E / (3 * (1 - 2 * NU)), rel=1e-12) and Gm == pytest.approx(G, rel=1e-12)
    deps = np.array([1e-4, -3e-5, 2e-5, 4e-5, -1e-5, 2.5e-5])
    tr = deps[:3].sum()
    dsig = np.empty(6)
    dsig[:3] = K * tr + 2 * Gm * (deps[:3] - tr / 3)
    dsig[3:] = 2 * Gm * deps[3:]
    s0 = (1e3, -2e3, 5e2, 1e2, 0.0, -3e2)
    end = np.asarray(s0) + dsig
    assert el._tangent_ratio(props, s0, end, deps, 0.01) == pytest.approx(1.0, rel=1e-12)
    assert el._tangent_ratio(props, s0, np.asarray(s0), deps, 0.01) == 0.01
    assert el._tangent_ratio(props, s0, np.asarray(s0) - dsig, deps, 0.05) == 0.05
    vol = np.array([1e-4, 1e-4, 1e-4, 0.0, 0.0, 0.0])
    half = np.asarray(s0) + 0.5 * K * 3e-4 * np.array([1, 1, 1, 0, 0, 0])
    assert el._tangent_ratio(props, s0, half, vol, 0.01) == pytest.approx(0.5, rel=1e-12)
    assert el._tangent_ratio(props, s0, np.asarray(s0), np.zeros(6), 0.01) == 1.0


def _sheared_cube_with_hourglass(material, tangent):
    # one cube driven kinematically: a simple shear rate v_x = g z plus the xi-eta hourglass
    # pattern in x, every node prescribed (the centre strain is the shear, the mode is the pattern)
    mesh = box_mesh([0.0, 0.1], [0.0, 0.1], [0.0, 0.1])
    model = FEModel(mesh, [material])
    model.initial_stress(np.array([-30e3, -30e3, -30e3, 0.0, 0.0, 0.0]))
    pat = np.zeros(mesh.n_nodes)
    pat[mesh.conn[0]] = el.GAMMA[6]
    rate, amp = 2.0, 2e-3                        # shear rate [1/s], mode velocity [m/s]

    def vel(t, dt, x):
        v = np.zeros_like(x)
        v[:, 0] = rate * mesh.X[:, 2] + amp * pat
        return v
    model.prescribe_velocity("all", "xyz", vel, field=True)
    st = ExplicitSettings(t_end=0.02, dt_max=2e-5, bulk_linear=0.0, bulk_quadratic=0.0, progress=False,
                          hourglass_tangent=tangent)
    return run(model, st)


def test_tangent_scaled_hourglass_stiffness_follows_the_soil_into_plastic_flow():
    """A soil cube sheared to 4 % through its yield surface with an hourglass mode on top: with the
    tangent-scaled stiffness the mode's stored hourglass energy falls to a small part of the
    elastic scaling's, the centre stress is the same bit for bit (the control does not touch it);
    an elastic cube's hourglass energy is the same with and without the setting."""
    from solver.fe import load_fe_soil
    soil = load_fe_soil("test_field_soil_fitted.toml").material()
    a, b = _sheared_cube_with_hourglass(soil, None), _sheared_cube_with_hourglass(soil, 0.01)
    assert np.any(a.state[:, 2] != 0)                      # it did flow plastically
    assert np.array_equal(a.sig, b.sig)
    assert 0.0 < b.energies["hourglass"] < 0.2 * a.energies["hourglass"]
    ea = _sheared_cube_with_hourglass(linear_elastic(E, NU, RHO), None)
    eb = _sheared_cube_with_hourglass(linear_elastic(E, NU, RHO), 0.01)
    assert eb.energies["hourglass"] == ea.energies["hourglass"] > 0.0


def test_hourglass_tangent_setting_is_checked():
    from solver.errors import KimaValueError
    for bad in (0.0, -0.1, 1.5, float("nan"), "x"):
        with pytest.raises(KimaValueError) as e:
            ExplicitSettings(t_end=1.0, hourglass_tangent=bad).validate()
        assert e.value.field == "hourglass_tangent"


def test_hourglass_viscous_form_dissipates():
    r = _hourglass_run(0.0, 0.1, 5e-3, 1e-4)
    ke = r.history["kinetic_J"]
    assert ke[-1] < 0.5 * ke[0]
    assert r.energies["hourglass"] == pytest.approx(ke[0] - ke[-1], rel=1e-3)


def test_node_map_gather_equals_an_independent_scatter():
    """Every element corner is gathered exactly once at its node (shuffled elements)."""
    m = box_mesh(np.linspace(0, 1, 5), np.linspace(0, 1, 4), np.linspace(0, 1, 3))
    rng = np.random.default_rng(1)
    conn = m.conn[rng.permutation(m.n_elements)]
    nptr, nent = el.node_element_map(conn, m.n_nodes)
    assert np.array_equal(np.sort(nent), np.arange(conn.size))
    fe = rng.normal(size=(conn.size, 3))
    f = np.zeros((m.n_nodes, 3))
    el.gather_forces(fe, (nptr, nent), f)
    ref = np.zeros_like(f)
    np.add.at(ref, conn.ravel(), fe)
    assert np.abs(f - ref).max() < 1e-13


@pytest.mark.skipif(__import__("numba").config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_cap_run_is_bit_identical_on_one_and_two_threads():
    """One parallel element pass + node gather: no race, no thread-count dependence."""
    from solver.fe import load_fe_soil
    soil = load_fe_soil("chapter5_soil.toml").material()
    out = []
    for thr in (1, 2):
        mesh = box_mesh(np.linspace(0, 0.08, 9), np.linspace(0, 0.04, 5), np.linspace(-0.04, 0, 5))
        model = FEModel(mesh, [soil])
        model.fix("zmin")
        model.roller("xmin", "x")
        model.roller("ymin", "y")
        top = mesh.nodes_in_box((0.0, 0.0, -1e-9), (0.04, 0.04, 1e-9))
        model.prescribe_velocity(top, "z", lambda t: -0.5 * min(1.0, t / 2e-3))
        r = run(model, ExplicitSettings(t_end=4e-3, threads=thr, progress=False))
        out.append(r)
    a, b = out
    assert a.n_steps == b.n_steps and a.n_steps > 50
    assert np.max(a.state[:, 1]) > 0.0            # the cap yielded
    for k in ("u", "v", "sig", "state"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.energies["internal"] == pytest.approx(b.energies["internal"], rel=1e-12)


def test_element_pass_does_not_depend_on_the_worker_count():
    """The dynamic schedule (workers taking chunks from a shared counter): any worker count
    gives bit-identical element results and the same work sums (up to their summation order)."""
    from solver.fe import load_fe_soil
    from solver.fe.explicit import _Engine
    soil = load_fe_soil("chapter5_soil.toml").material()
    n = 6                                   # 216 elements: 4 chunks, the last one partial
    c = np.linspace(0.0, 0.03, n + 1)
    mesh, _ = _distorted_mesh(n, amp=0.15, seed=3)
    mesh = Mesh(mesh.X * 0.03, mesh.conn, node_sets=mesh.node_sets)
    eng = _Engine(FEModel(mesh, [soil]), ExplicitSettings(t_end=1.0))
    rng = np.random.default_rng(5)
    eng.v[:] = 0.5 * rng.standard_normal(eng.v.shape)
    eng.v[:, 2] -= 20.0 * (mesh.X[:, 2] - c[0]) / 0.03        # compaction onto the cap
    eng.element_pass(0.0, update=False)
    dt = 1e-6
    for _ in range(20):
        eng.x += dt * eng.v
        eng.element_pass(dt)
    assert np.max(eng.state[:, 1]) > 0.0                      # plastic compaction
    eng.x += dt * eng.v
    eng.cp[el.C_DT], eng.cp[el.C_UPD] = dt, 1.0
    res = []
    for nw in (1, 2, 3, 7):
        st = (eng.sig.copy(), eng.state.copy(), eng.hg.copy(), eng.edt.copy(), eng.vol.copy())
        fe = eng.fe.copy()
        eng.cp[el.C_NW] = nw
        w = el.internal_forces((eng.x, eng.v, fe), eng.elems, eng.mats, st, eng.cp, eng.upd)
        res.append((fe,) + st + (w,))
    for r in res[1:]:
        for a, b in zip(res[0][:6], r[:6]):
            assert np.array_equal(a, b)
        assert r[6][3] == res[0][6][3] == 0
        assert r[6][:3] == pytest.approx(res[0][6][:3], rel=1e-12, abs=1e-300)
    assert res[0][6][1] != 0.0                                # hourglass work present


def test_element_hourglass_work_sums_to_the_hourglass_energy():
    """FEResult.hourglass_work (per element, accumulated in the kernel) adds up to the run's
    hourglass energy (accumulated from the per-step reductions), and sits where the mode is."""
    mesh = box_mesh(np.linspace(0, 0.2, 3), np.linspace(0, 0.1, 2), np.linspace(0, 0.1, 2))
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    # an xi-eta hourglass pattern on the first element's nodes only
    X = mesh.X
    v = np.zeros_like(X)
    e0 = mesh.conn[0]
    xi = np.sign(X[e0, 0] - X[e0, 0].mean())
    eta = np.sign(X[e0, 1] - X[e0, 1].mean())
    v[e0, 2] = 0.01 * xi * eta
    model.initial_velocity(v)
    r = run(model, ExplicitSettings(t_end=2e-4, progress=False, threads=1))
    w = r.hourglass_work
    assert w.shape == (mesh.n_elements,)
    assert r.energies["hourglass"] > 0.0
    assert w.sum() == pytest.approx(r.energies["hourglass"], rel=1e-10)
    assert w[0] > w[1] > 0.0
