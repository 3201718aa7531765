"""The two-mass model of the subcycled interface (solver/fe/stagger.py)."""

import math

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe.stagger import stagger_spectral_radius, stagger_step_matrix


def test_uncoupled_nodes_follow_central_difference_closed_form():
    """Without the penalty each node is a central-difference oscillator: lambda^2 - (2 - r) lambda
    + 1 = 0, so |lambda| = 1 for r <= 4 and (r - 2 + sqrt((r - 2)^2 - 4)) / 2 beyond (the tire node:
    per substep, so its N-th power per soil step)."""
    for r in (0.5, 2.0, 3.9):
        assert stagger_spectral_radius(0.0, r, 1.0, 1, 1.0) == pytest.approx(1.0, abs=1e-9)
        assert stagger_spectral_radius(0.0, 1.0, r, 22, 0.1) == pytest.approx(1.0, abs=1e-9)
    for r in (4.5, 6.0):
        closed = 0.5 * (r - 2.0 + math.sqrt((r - 2.0) ** 2 - 4.0))
        assert stagger_spectral_radius(0.0, r, 1.0, 1, 1.0) == pytest.approx(closed, rel=1e-9)
        assert stagger_spectral_radius(0.0, 1.0, r, 8, 1.0) == pytest.approx(closed ** 8, rel=1e-9)   # per substep


def test_penalty_spring_alone_is_the_two_body_oscillator_at_one_substep():
    """One substep, no own springs: the relative motion is an oscillator of k (1/m_s + 1/m_t); the
    staggered update is stable below a limit and grows far beyond it."""
    assert stagger_spectral_radius(0.5, 0.0, 0.0, 1, 1.0) <= 1.0 + 1e-9
    assert stagger_spectral_radius(8.0, 0.0, 0.0, 1, 1.0) > 1.5


def test_the_scheme_is_neutral_for_soft_penalties_over_the_towed_runs_range():
    """docs/fe_rolling.md "The tread-soil penalty": no growth for soil-side ratios <= 0.05 at 22
    substeps over own springs 0.05-3.2 and mass ratios 0.003-3."""
    worst = 0.0
    for rs in np.linspace(0.002, 0.05, 6):
        for own in np.linspace(0.05, 3.2, 6):
            for m in np.geomspace(0.003, 3.0, 5):
                worst = max(worst, stagger_spectral_radius(rs, own, own, 22, m))
    assert worst == pytest.approx(1.0, abs=1e-9)


def test_bad_input_names_the_field():
    for kw, field in ((dict(substeps=0), "substeps"), (dict(substeps=2.5), "substeps"),
                      (dict(soil_ratio=float("nan")), "soil_ratio"), (dict(tire_own=-1.0), "tire_own"),
                      (dict(mass_ratio=0.0), "mass_ratio")):
        args = dict(soil_ratio=0.1, soil_own=1.0, tire_own=1.0, substeps=4, mass_ratio=1.0)
        args.update(kw)
        with pytest.raises(KimaValueError) as ei:
            stagger_step_matrix(**args)
        assert ei.value.field == field
