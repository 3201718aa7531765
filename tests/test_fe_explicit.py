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
