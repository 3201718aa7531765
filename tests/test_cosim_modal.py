"""Modal view (solver.cosim.modal): closed forms and the KIMA drop's vertical mode."""

import math
from pathlib import Path

import numpy as np

from solver import ModelConfig, Soil, Tire
from solver.cosim import DirectTire, DropDriveTest, MasterConfig
from solver.cosim.modal import continuous_eigen, modal_analysis, modes

TIRE = Tire.bridgestone_10_00_20()


def test_step_map_of_a_damped_oscillator_gives_its_frequency_and_damping():
    # exact one-step map of x'' + 2 zeta w x' + w^2 x = 0 (matrix exponential): the view recovers w, zeta
    from scipy.linalg import expm

    w, zeta, h = 2 * math.pi * 3.0, 0.05, 1e-3
    A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    m = modes(None, 1, ["v"], eigen=continuous_eigen(expm(A * h), h))[0]
    assert abs(m.frequency - w * math.sqrt(1 - zeta ** 2) / (2 * math.pi)) < 1e-9
    assert abs(m.damping_ratio - zeta) < 1e-9


def test_drop_vertical_mode_matches_the_contact_stiffness():
    # rigid tire settled under 30 kN (phase 1, only z free): f = sqrt(k / m) / 2 pi with k = -dFz/dz
    # of the tire probed independently (steps from the saved state at z +- dz)
    mech = DropDriveTest(t_drive=10.0)
    tire = DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(mode="rigid"))
    cfg = MasterConfig(macro_step=1e-4, jacobian="diagonal", jacobian_interval=10)
    ms = modal_analysis(mech, [tire], 0.3, cfg)
    vertical = [m for m in ms if m.frequency > 1.0]
    assert len(vertical) == 1 and vertical[0].dominant(1) == ["vz"]
    from solver.cosim.master import run  # the settled hub height of an identical run

    tire2 = DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(mode="rigid"))
    res = run(DropDriveTest(t_drive=10.0), [tire2], 0.3, cfg.replace(record_every=1))
    z0 = res["wheel.z"][-1]
    dz = 1e-5
    f = []
    for zz in (z0 + dz, z0 - dz):
        s = tire2.get_state()
        f.append(tire2.step(0.3, np.array([0.0, zz, 0.0, 0.0, 0.0, 0.0]), 1e-4)[2])
        tire2.set_state(s)
    k = -(f[0] - f[1]) / (2 * dz)
    f_expect = math.sqrt(k / mech.mass) / (2 * math.pi)
    f_nat = abs(vertical[0].eigenvalue) / (2 * math.pi)      # undamped natural frequency
    assert abs(f_nat - f_expect) < 0.03 * f_expect, (f_nat, f_expect)
    assert vertical[0].damping_ratio > 0.05                  # the reload damping (c_h = 0.5 s/m) acts


def test_modal_cli_refuses_a_bad_variant_and_operating_time(capsys):
    from solver.cli import main

    scn = str(Path(__file__).resolve().parents[1] / "scenarios" / "adams_drop_drive.toml")
    assert main(["modal", scn, "--variant", "nope", "--quiet"]) == 1
    assert "variant" in capsys.readouterr().err
    assert main(["modal", scn, "--t-op", "-1", "--quiet"]) == 1
    assert "t_op" in capsys.readouterr().err
