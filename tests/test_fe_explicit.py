"""Explicit central-difference dynamics (solver.fe.explicit): wave speed, energy balance,
plane-strain slab vs 3-D strip, mass scaling, bad input refused, instability stop."""

import math

import numpy as np
import pytest

from solver._jit import njit
from solver.errors import FEInstabilityError, KimaModeError, KimaValueError
from solver.fe import (ExplicitSettings, FEModel, box_mesh, linear_elastic, load_fe_soil,
                       plane_strain_slab, read_history, require_unscaled, run)
from solver.fe.element import SIG_UPDATE, SIG_WAVE

E, NU, RHO = 10e6, 0.3, 1500.0
M_WAVE = E * (1 - NU) / ((1 + NU) * (1 - 2 * NU))
C_WAVE = math.sqrt(M_WAVE / RHO)


def _half_time(t, u):
    """Time at which u first reaches half its final value (linear interpolation)."""
    target = 0.5 * u[-1]
    k = int(np.argmax(u >= target))
    return t[k - 1] + (target - u[k - 1]) * (t[k] - t[k - 1]) / (u[k] - u[k - 1])


def test_1d_wave_speed():
    """A smooth velocity pulse travels along a laterally held bar at c = sqrt(M / rho)."""
    h, n = 0.005, 200
    mesh = box_mesh(np.linspace(0, n * h, n + 1), [0.0, h], [0.0, h])
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    model.fix("all", "yz")                                   # uniaxial strain: modulus M
    T = 20 * h / C_WAVE
    model.prescribe_velocity("xmin", "x",
                             lambda t: 0.01 * math.sin(math.pi * t / T) ** 2 if t < T else 0.0)
    x1, x2 = 0.25, 0.75
    model.probe("p1", mesh.nodes_in_box((x1, 0, 0), (x1, h, h)))
    model.probe("p2", mesh.nodes_in_box((x2, 0, 0), (x2, h, h)))
    t_end = T + (x2 + 0.1) / C_WAVE
    r = run(model, ExplicitSettings(t_end=t_end, history_interval=t_end / 2000, progress=False))
    t = r.history["time_s"]
    c = (x2 - x1) / (_half_time(t, r.history["p2_u_x_m"]) - _half_time(t, r.history["p1_u_x_m"]))
    assert c == pytest.approx(C_WAVE, rel=0.01)


def test_energy_balance_elastic_vibration_with_gravity_and_loading():
    mesh = box_mesh(np.linspace(0, 0.1, 6), np.linspace(0, 0.1, 6), np.linspace(-0.1, 0, 6))
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)], gravity=(0.0, 0.0, -9.81))
    model.fix("zmin")
    model.symmetry("xmin")
    v0 = np.zeros((mesh.n_nodes, 3))
    v0[:, 0] = 0.05 * (mesh.X[:, 2] + 0.1) / 0.1           # shear vibration, bottom fixed
    v0[mesh.node_sets["xmin"], 0] = 0.0
    v0[mesh.node_sets["zmin"], 0] = 0.0
    model.initial_velocity(v0)
    model.prescribe_velocity("zmax", "z", lambda t: -0.02 * min(t / 2e-3, 1.0), name="top")
    r = run(model, ExplicitSettings(t_end=6e-3, progress=False))
    en = r.energies
    # energy really moves between the forms, and the independent sums balance
    assert en["internal"] > 0.2 * en["kinetic"] > 0.0
    assert en["external_work"] > 0.0
    assert en["balance_error"] < 5e-3
    # along the run the central-difference energy oscillates by O((omega dt)^2) ~ 1 %
    assert np.all(r.history["balance_error"][1:] < 2e-2)


def test_slab_equals_3d_strip_under_plane_strain_loading():
    """The one-layer slab and a three-layer strip with rollers on its y faces agree."""
    soil = load_fe_soil("chapter5_soil.toml").material()
    xs = np.linspace(0, 0.08, 9)
    zs = np.linspace(-0.06, 0, 7)
    t = 0.01
    loads = {}
    for label, mesh in (("slab", plane_strain_slab(xs, zs, t)),
                        ("strip", box_mesh(xs, np.linspace(0, 3 * t, 4), zs))):
        model = FEModel(mesh, [soil])
        model.fix("zmin")
        model.symmetry("xmin")
        model.roller("xmax", "x")
        if not mesh.plane_strain:
            model.roller("ymin", "y")
            model.roller("ymax", "y")
        top = mesh.nodes_in_box((0, -1, 0), (0.04, 1, 0))   # a footing on half the surface
        model.prescribe_velocity(top, "z", lambda tt: -0.5 * min(tt / 2e-3, 1.0), name="foot")
        r = run(model, ExplicitSettings(t_end=6e-3, progress=False))
        width = np.ptp(mesh.X[:, 1])
        loads[label] = (r.history["foot_RF_z_N"] / width, r.state[:, 1].max(),
                        r.energies["plastic"] / width)
    fs, fst = loads["slab"][0], loads["strip"][0]
    assert loads["slab"][1] > 1e-3                          # the soil did compact plastically
    assert np.allclose(fs, fst, rtol=1e-6, atol=1e-9 * np.abs(fs).max())
    assert loads["slab"][2] == pytest.approx(loads["strip"][2], rel=1e-6)


def test_mass_scaling_is_recorded_and_refusable():
    mesh = box_mesh(np.linspace(0, 0.05, 3), np.linspace(0, 0.05, 3), np.linspace(0, 0.05, 3))
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    model.fix("zmin")
    model.prescribe_velocity("zmax", "z", -0.01)
    base = run(model, ExplicitSettings(t_end=2e-3, progress=False))
    assert not base.mass_scaled and base.mass_scale_factor == 1.0
    assert require_unscaled(base) is base
    target = 3.0 * base.history["dt_s"][0]              # the initial stable step x 3
    ms = run(model, ExplicitSettings(t_end=2e-3, mass_scaling_dt=target, progress=False))
    assert ms.mass_scaled
    # uniform cubes: every element's density is scaled by (target / dt)^2 = 9
    assert ms.mass_scale_factor == pytest.approx(9.0, rel=1e-6)
    assert ms.added_mass_fraction == pytest.approx(8.0, rel=1e-6)
    assert ms.history["dt_s"][0] == pytest.approx(target, rel=1e-9)
    with pytest.raises(KimaModeError, match="mass-scaled"):
        require_unscaled(ms, "calibration of c_s")


@pytest.mark.parametrize("kw, field", [
    (dict(t_end=-1.0), "t_end"), (dict(safety=1.5), "safety"),
    (dict(bulk_linear=float("nan")), "bulk_linear"), (dict(field_format="vtk"), "field_format"),
    (dict(hourglass_stiffness=-0.1), "hourglass_stiffness"),
    (dict(mass_scaling_dt=0.0), "mass_scaling_dt"), (dict(max_steps=3), "max_steps")])
def test_bad_settings_refused_before_the_run(kw, field, tmp_path):
    mesh = box_mesh([0.0, 0.01], [0.0, 0.01], [0.0, 0.01])
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    args = dict(t_end=1e-3, output_dir=tmp_path, progress=False)
    args.update(kw)
    with pytest.raises(KimaValueError) as ei:
        run(model, ExplicitSettings(**args))
    assert ei.value.field == field
    assert not list(tmp_path.iterdir())                     # nothing was written


def test_bad_model_input_refused():
    mesh = box_mesh([0.0, 0.01], [0.0, 0.01], [0.0, 0.01])
    mat = linear_elastic(E, NU, RHO)
    bad = mat.props.copy()
    bad[1] = -1.0
    with pytest.raises(KimaValueError, match="density"):
        FEModel(mesh, [bad])
    model = FEModel(mesh, [mat])
    with pytest.raises(KimaValueError, match="unknown node set"):
        model.fix("top")
    with pytest.raises(KimaValueError, match="dofs"):
        model.fix("zmin", "w")
    with pytest.raises(KimaValueError, match="initial_stress"):
        model.initial_stress([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(KimaValueError, match="value"):
        model.prescribe_velocity("zmax", "z", float("inf"))
    with pytest.raises(KimaValueError, match="gravity"):
        FEModel(mesh, [mat], gravity=(0.0, 9.81))


# A deliberately wrong material kernel pair: Hooke's law of props [kind, rho, E, nu] with a wave
# modulus reported 100x too small, so the engine's step is 10x the stable one.  Module level (a
# kernel compiled inside a test and collected afterwards leaves a dead weak proxy behind that
# other tests' gc scans trip over); no disk cache for a test-local kernel.
@njit(SIG_UPDATE, cache=False)
def _lying_update(props, sig, state, deps, F, dt):
    E_, nu = props[2], props[3]
    lam = E_ * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    G = E_ / (2.0 * (1.0 + nu))
    tr = deps[0] + deps[1] + deps[2]
    for k in range(3):
        sig[k] += lam * tr + 2.0 * G * deps[k]
        sig[k + 3] += 2.0 * G * deps[k + 3]


@njit(SIG_WAVE, cache=False)
def _lying_wave(props):
    E_, nu = props[2], props[3]
    return 0.01 * E_ * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


def test_instability_stops_naming_step_time_element_and_keeps_output(tmp_path):
    """A wave modulus reported 100x too small gives a 10x too large step: the run must stop."""
    mesh = box_mesh(np.linspace(0, 0.05, 6), np.linspace(0, 0.05, 6), np.linspace(0, 0.05, 6))
    mat = linear_elastic(E, NU, RHO)
    model = FEModel(mesh, [mat], kernels=(_lying_update, _lying_wave))
    model.fix("zmin")
    model.prescribe_velocity("zmax", "z", -0.01)
    st = ExplicitSettings(t_end=0.5, output_dir=tmp_path, name="unstable", progress=False,
                          history_interval=1e-3, png=False)
    with pytest.raises(FEInstabilityError) as ei:
        run(model, st)
    err = ei.value
    assert err.step > 0 and 0.0 < err.time < 0.5 and 0 <= err.element < mesh.n_elements
    assert f"step {err.step}" in str(err) and f"element {err.element}" in str(err)
    hist = read_history(tmp_path / "unstable_history.csv")
    assert hist["time_s"].size >= 1 and hist["time_s"][-1] <= err.time
    assert (tmp_path / "unstable_fields.pvd").is_file()


def test_cap_dissipation_is_booked_per_reference_volume():
    """Hydrostatic compaction of one cap element (every node prescribed): the plastic energy
    the engine reports equals the closed form W_p = integral p_b(kappa) V(kappa) d kappa along
    the hardening curve, with V = V0 exp(-kappa - p_b/K) (log volumetric strain = plastic +
    elastic p/K). The cap books its dissipation per current volume and converts it with det F;
    with F = identity (the engine's old behaviour for the cap) the reported energy is high by
    1/J (about 11 % here) and this test fails. The engine's backward-Euler dissipation is first
    order in the step: about 0.2 % at the ~400 steps of this run."""
    import tomllib
    from importlib.resources import files
    path = files("solver") / "data/fe/chapter5_soil.toml"
    soil = load_fe_soil(str(path)).material()
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)["fe_soil"]
    ek = np.asarray(raw["hardening"]["vol_plastic_strain"])
    pk = np.asarray(raw["hardening"]["yield_stress_MPa"]) * 1e6
    mesh = box_mesh(np.linspace(0, 0.1, 2), np.linspace(0, 0.1, 2), np.linspace(-0.1, 0, 2))
    model = FEModel(mesh, [soil])
    for ax in "xyz":
        model.fix(f"{ax}min", ax)
        model.prescribe_velocity(f"{ax}max", ax, -0.035)     # uniform triaxial compaction
    r = run(model, ExplicitSettings(t_end=0.1, progress=False))
    sig = r.sig[0]
    p = -sig[:3].sum() / 3.0
    assert np.allclose(sig[:3], -p, rtol=1e-9) and np.all(np.abs(sig[3:]) < 1e-6 * p)
    x = mesh.X + r.u
    J = float(np.prod(x.max(axis=0) - x.min(axis=0))) / 1e-3
    assert J < 0.92 and r.n_steps > 300                       # a compaction the bug would show
    K = soil.props[2] / (3.0 * (1.0 - 2.0 * soil.props[3]))
    kap = np.linspace(0.0, r.state[0, 1], 100001)
    pb = np.interp(raw["initial_vol_plastic_strain"] + kap, ek, pk)
    f = pb * 1e-3 * np.exp(-kap - pb / K)
    plastic = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(kap)))
    assert abs(p - pb[-1]) < 1e-3 * p                         # on the cap at the end
    assert abs(r.energies["plastic"] - plastic) < 1e-2 * plastic


# ---- variable mass scaling (ExplicitSettings.mass_rescale_interval; docs/fe.md "Variable mass scaling")

NU_FLAT = 0.45          # nearly incompressible: a squeezed element flattens at nearly constant volume


def _squeezed_block(v_top, ramp, gravity=(0.0, 0.0, 0.0)):
    """A quarter block 0.02 x 0.02 x 0.04 m (2 x 2 x 4 elements) on rollers, its top pushed down at
    ``v_top`` [m/s] (reached over ``ramp`` [s]): the elements flatten, their stable steps fall."""
    mesh = box_mesh(np.linspace(0, 0.02, 3), np.linspace(0, 0.02, 3), np.linspace(0, 0.04, 5))
    model = FEModel(mesh, [linear_elastic(E, NU_FLAT, RHO)], gravity=gravity)
    model.roller("zmin", "z")
    model.roller("xmin", "x")
    model.roller("ymin", "y")
    model.prescribe_velocity("zmax", "z", lambda t: -v_top * min(t / ramp, 1.0), name="top")
    return model


def _slow_squeeze():
    """Half the height at 0.5 m/s (quasi-static: kinetic energy ~1e-4 of the work)."""
    return _squeezed_block(0.5, 2e-3), 0.5 * 0.04 / 0.5 + 1e-3


def _target():
    """Twice the initial stable step of the blocks' 10 mm cubes at rest (a mass factor of 4 at the
    start): 0.9 (l/c)(sqrt(1 + b1^2) - b1), l = h / sqrt(3)."""
    h = 0.01 / math.sqrt(3.0)                       # FB length of the 10 mm cubes
    c = math.sqrt(E * (1 - NU_FLAT) / ((1 + NU_FLAT) * (1 - 2 * NU_FLAT)) / RHO)
    return 2.0 * 0.9 * (h / c) * (math.sqrt(1 + 0.06 ** 2) - 0.06)


def _record(monkeypatch, what):
    """Record (m, v, scale) before and after every rescaling event of the runs that follow (the
    events that raised an element)."""
    from solver.fe import explicit as ex
    real = ex._MassRescaler.event

    def event(self):
        eng = self.eng
        before = (eng.m.copy(), eng.v.copy(), eng.mscale.copy())
        real(self)
        if np.array_equal(eng.mscale, before[2]):
            return
        what.append((before, (eng.m.copy(), eng.v.copy(), eng.mscale.copy()), eng.mask.copy()))

    monkeypatch.setattr(ex._MassRescaler, "event", event)


def _same_result(a, b):
    for k in ("u", "v", "sig", "state", "hourglass_work"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert list(a.history) == list(b.history)
    for k in a.history:
        assert np.array_equal(a.history[k], b.history[k]), k
    assert a.energies == b.energies
    for k in ("n_steps", "t", "dt_min", "dt_last", "mass_scaled", "mass_scale_factor",
              "added_mass_fraction", "mass_rescale_events"):
        assert getattr(a, k) == getattr(b, k), k


def test_variable_mass_scaling_off_is_bit_identical():
    """Interval None or 0 (whatever the cap) is the run without the setting: every array, history
    column and energy identical; no rescaling columns. (Checked once against the code before the
    setting existed, in a separate process: the same 104 arrays of this block and of the tiny
    subcycled rolling model bit-identical.)"""
    model = _squeezed_block(0.5, 2e-3, gravity=(0.0, 0.0, -9.81))
    base = dict(t_end=0.01, mass_scaling_dt=_target(), rayleigh_alpha=5.0, progress=False)
    ref = run(model, ExplicitSettings(**base))
    assert ref.mass_scaled and "mass_scaling" not in ref.energies and "mass_scaling_J" not in ref.history
    for extra in (dict(mass_rescale_interval=None), dict(mass_rescale_interval=0),
                  dict(mass_rescale_interval=0, mass_scale_max=2.0)):
        _same_result(ref, run(model, ExplicitSettings(**base, **extra)))
    on = run(model, ExplicitSettings(**base, mass_rescale_interval=1))
    assert on.mass_rescale_events > 0 and not np.array_equal(on.u, ref.u)   # on: it does act


def _dt_rows(r, skip):
    """The history's steps after the first ``skip`` rows, without the landing on t_end."""
    t, dt = r.history["time_s"], r.history["dt_s"]
    keep = t + 2.6 * dt < t[-1]
    keep[:skip] = False
    return dt[keep]


def test_rescaling_holds_the_step_of_a_squeezed_block_which_falls_without_it():
    model, t_end = _slow_squeeze()
    T = _target()
    hist = dict(history_interval=1e-9, progress=False)        # a row per step
    off = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, **hist))
    d_off = _dt_rows(off, 1)
    assert off.history["dt_s"][0] == pytest.approx(T, rel=1e-9)
    assert d_off.min() < 0.85 * T                              # flattened: the step fell
    # the largest fall of the step over one step of the run without rescaling, for a step of T
    fall = float(np.max((1.0 - d_off[1:] / d_off[:-1]) * T / d_off[:-1]))
    assert 0.0 < fall < 3e-3
    from solver.fe.explicit import RESCALE_RTOL
    for k in (1, 10):
        on = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, mass_rescale_interval=k,
                                         mass_scale_max=math.inf, **hist))
        # from the first event on, the step is at most the rescaling's dead band and k steps' fall
        # (+ 10 %) below the target, and not above it by more than the bulk viscosity's flicker
        d = _dt_rows(on, k + 1)
        assert d.min() >= T * (1.0 - RESCALE_RTOL - 1.1 * k * fall), k
        assert d.max() <= T * 1.01
        assert on.n_steps < off.n_steps
        assert on.mass_rescale_events > 0 and on.mass_rescaled_elements == model.mesh.n_elements
        assert on.mass_scale_factor > 4.0 * 1.2 and on.added_mass_fraction > off.added_mass_fraction
        assert on.history["mass_scale_max"][-1] == on.mass_scale_factor


def test_rescaling_keeps_each_nodes_momentum(monkeypatch):
    """At every event: masses only grow, exactly on the nodes of raised elements; on each free dof
    m' v' = m v (to round-off), a prescribed dof keeps its velocity. A free block (no supports, no
    gravity) flattening under its own inertia while it drifts keeps its total momentum over a run
    of events (keeping v instead would add sum (m' - m) v)."""
    events = []
    _record(monkeypatch, events)
    model, t_end = _slow_squeeze()
    run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=_target(),
                                mass_rescale_interval=3, progress=False))
    assert len(events) > 10
    conn = model.mesh.conn
    for (m0, v0, s0), (m1, v1, s1), mask in events:
        raised = np.flatnonzero(s1 > s0)
        moved = np.flatnonzero(m1 != m0)
        assert raised.size and np.array_equal(moved, np.unique(conn[raised]))
        assert np.all(m1[moved] > m0[moved])
        free = mask == 0
        p0, p1 = m0[:, None] * v0, m1[:, None] * v1
        assert np.all(np.abs(p1 - p0)[free] <= 4e-16 * np.abs(p0)[free])
        assert np.array_equal(v1[~free], v0[~free])
        assert np.any(v1[free] != v0[free])                   # the free dofs did slow down
    # the free flattening block
    events.clear()
    mesh = box_mesh(*(np.linspace(-0.02, 0.02, 5),) * 3)
    fb = FEModel(mesh, [linear_elastic(E, NU_FLAT, RHO)])
    X = mesh.X
    a = 500.0                                                  # isochoric: flatten along z
    drift = np.array([1.0, -2.0, 0.5])
    fb.initial_velocity(np.stack([0.5 * a * X[:, 0], 0.5 * a * X[:, 1], -a * X[:, 2]], axis=1) + drift)
    T = _target()
    r = run(fb, ExplicitSettings(t_end=2e-3, mass_scaling_dt=T, mass_rescale_interval=1,
                                 mass_scale_max=math.inf, progress=False))
    assert r.mass_rescale_events > 5 and r.added_mass_fraction > 3.05
    (m_start, v_start, _), _, _ = events[0]
    _, (m_end, _, _), _ = events[-1]
    P0 = (m_start[:, None] * v_start).sum(axis=0)
    P = (m_end[:, None] * r.v).sum(axis=0)
    assert np.allclose(P0, drift * m_start.sum(), rtol=1e-12)
    assert np.allclose(P, P0, rtol=1e-12, atol=0.0)
    kept_v = (m_end[:, None] * r.v).sum(axis=0) + ((m_end - m_start)[:, None] * r.v).sum(axis=0)
    assert not np.allclose(kept_v, P0, rtol=1e-3)              # what keeping v would have meant


def test_rescaling_energy_balance_closes_only_with_the_mass_scaling_column():
    """A fast squeeze (5 m/s, kinetic energy ~4 % of the work) rescaled at every step: with the
    kinetic energy the mass increases removed (``mass_scaling``) on the right-hand side the balance
    closes as tightly as the run without rescaling; without that column it misses by ~100x more."""
    model = _squeezed_block(5.0, 1e-3)
    t_end = 0.4 * 0.04 / 5.0 + 5e-4
    T = _target()
    off = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, progress=False))
    on = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, mass_rescale_interval=1,
                                     mass_scale_max=math.inf, progress=False))
    en = on.energies
    assert en["mass_scaling"] > 0.0 and on.mass_rescale_events > 20
    assert on.history["mass_scaling_J"][-1] == en["mass_scaling"]
    err_off = off.energies["balance_error"]
    assert en["balance_error"] < max(10.0 * err_off, 5e-5)
    lhs = en["external_work"] + on.history["kinetic_J"][0]     # T_0 = 0 here
    rhs = en["internal"] + en["kinetic"] + en["viscous"]
    assert abs(lhs - rhs - en["mass_scaling"]) / lhs == pytest.approx(en["balance_error"], rel=1e-6)
    err_without = abs(lhs - rhs) / lhs
    assert err_without > 30.0 * en["balance_error"] and err_without > 1e-3


def test_rescaled_factors_never_decrease_and_the_cap_lets_the_step_fall(monkeypatch):
    events = []
    _record(monkeypatch, events)
    model, t_end = _slow_squeeze()
    T = _target()
    hist = dict(history_interval=1e-9, progress=False)
    off = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, **hist))
    cap = 4.0 * 1.2                                            # 20 % above the start's factor 4
    r = run(model, ExplicitSettings(t_end=t_end, mass_scaling_dt=T, mass_rescale_interval=1,
                                    mass_scale_max=cap, **hist))
    assert events
    for (_, _, s0), (_, _, s1), _ in events:
        assert np.all(s1 >= s0) and np.all(s1 <= cap)
    assert np.all(np.diff(r.history["mass_scale_max"]) >= 0.0)
    assert np.all(np.diff(r.history["added_mass_fraction"]) >= 0.0)
    # every element reached the cap and then let its step fall: the block's uniform elements at
    # the end step sqrt(cap / 4) longer than without rescaling (the step ~ sqrt(mass))
    assert r.mass_scale_factor == cap and r.mass_rescale_capped == model.mesh.n_elements
    assert r.dt_min < 0.9 * T
    d_on, d_off = _dt_rows(r, 2)[-1], _dt_rows(off, 2)[-1]
    assert d_on / d_off == pytest.approx(math.sqrt(cap / 4.0), rel=0.01)


def test_rescaling_leaves_a_subcycled_tail_alone(monkeypatch):
    """With a subcycled tail (FEModel.subcycle, 2 substeps) only the main part is rescaled: its
    factors rise and its step holds, the tail's factors stay those of its own start."""
    from solver.fe.mesh import Mesh
    events = []
    _record(monkeypatch, events)
    lo = box_mesh(np.linspace(0, 0.02, 3), np.linspace(0, 0.02, 3), np.linspace(0, 0.04, 5))
    up = box_mesh(np.linspace(0.1, 0.12, 3), np.linspace(0, 0.02, 3), np.linspace(0, 0.02, 3))
    n, e = lo.n_nodes, lo.n_elements
    mesh = Mesh(np.vstack([lo.X, up.X]), np.vstack([lo.conn, up.conn + n]),
                np.concatenate([np.zeros(e, np.int64), np.ones(up.n_elements, np.int64)]))
    model = FEModel(mesh, [linear_elastic(E, NU_FLAT, RHO), linear_elastic(4 * E, 0.3, RHO)])
    for ax in "xyz":
        model.fix(lo.node_sets[f"{ax}min"], ax)
        model.fix(up.node_sets[f"{ax}min"] + n, ax)
    model.prescribe_velocity(lo.node_sets["zmax"], "z", lambda t: -0.5 * min(t / 2e-3, 1.0))
    model.prescribe_velocity(up.node_sets["zmax"] + n, "z", lambda t: -0.5 * min(t / 2e-3, 1.0))
    T = _target()
    model.subcycle(n, e, 2, [], mass_scaling_dt=0.5 * T)
    r = run(model, ExplicitSettings(t_end=0.02, mass_scaling_dt=T, mass_rescale_interval=2,
                                    mass_scale_max=math.inf, progress=False))
    assert r.substeps == 2 * r.n_steps and r.mass_rescale_events > 5
    # the history says which part sets the step (the landing on t_end aside)
    h = r.history
    keep = h["time_s"] + 2.6 * h["dt_s"] < h["time_s"][-1]
    assert np.array_equal(h["dt_s"][keep], np.minimum(h["dt_main_bound_s"], h["dt_tail_bound_s"])[keep])
    (_, _, s_start), _, _ = events[0]
    _, (m_end, _, s_end), _ = events[-1]
    assert np.all(s_end[:e] > s_start[:e])
    assert np.array_equal(s_end[e:], s_start[e:])
    # the reported factors and added mass are the main part's, at the start and the end
    assert r.mass_rescale_factor == (s_start[:e].max(), s_end[:e].max())
    m_phys = m_end[:n].sum() / (1.0 + r.mass_rescale_added_fraction[1])
    assert r.mass_rescale_added_fraction[0] == pytest.approx(4.0 * 1.0 - 1.0, rel=1e-9)
    assert m_phys == pytest.approx(RHO * 0.02 * 0.02 * 0.04, rel=1e-12)


@pytest.mark.parametrize("kw, field", [
    (dict(mass_rescale_interval=-1), "mass_rescale_interval"),
    (dict(mass_rescale_interval=2.5), "mass_rescale_interval"),
    (dict(mass_rescale_interval="10"), "mass_rescale_interval"),
    (dict(mass_rescale_interval=True), "mass_rescale_interval"),
    (dict(mass_rescale_interval=10, mass_scaling_dt=None), "mass_rescale_interval"),
    (dict(mass_rescale_interval=10, mass_scale_max=0.5), "mass_scale_max"),
    (dict(mass_rescale_interval=10, mass_scale_max=float("nan")), "mass_scale_max"),
    (dict(mass_scale_max="large"), "mass_scale_max")])
def test_bad_rescaling_settings_refused_naming_the_field(kw, field, tmp_path):
    mesh = box_mesh([0.0, 0.01], [0.0, 0.01], [0.0, 0.01])
    model = FEModel(mesh, [linear_elastic(E, NU, RHO)])
    args = dict(t_end=1e-3, mass_scaling_dt=1e-5, output_dir=tmp_path, progress=False)
    args.update(kw)
    with pytest.raises(KimaValueError) as ei:
        run(model, ExplicitSettings(**args))
    assert ei.value.field == field
    assert not list(tmp_path.iterdir())


def test_roll_passes_variable_mass_scaling_through():
    """``roll(mass_rescale_interval=..., mass_scale_max=...)`` reaches the engine (off: the params as
    before, without the rescaling's keys; on: its record, whose start is the off run's scaling)."""
    from solver.fe.rolling import roll
    kw = dict(soil="chapter5", load=34e3, slip=0.2, travel=0.05, mesh="tiny", mass_scaling_dt=4e-4,
              load_time=0.1, ramp_time=0.05, progress=False)
    off = roll(**kw)
    on = roll(**kw, mass_rescale_interval=5, mass_scale_max=60.0)
    assert not any(k.startswith(("mass_rescale", "soil_mass", "soil_added")) for k in off.params)
    p = on.params
    assert p["mass_rescale_interval"] == 5 and p["mass_scale_max"] == 60.0
    assert p["soil_mass_scale_factor_start"] == off.params["mass_scale_factor"]
    assert p["soil_added_mass_fraction_start"] == off.params["added_mass_fraction"]
    assert p["soil_mass_scale_factor"] >= p["soil_mass_scale_factor_start"]
    assert p["soil_mass_scale_factor"] <= 60.0 and p["mass_rescale_events"] >= 0
    with pytest.raises(KimaValueError) as ei:
        roll(**kw, mass_rescale_interval=5, mass_scale_max=0.5)
    assert ei.value.field == "mass_scale_max"
