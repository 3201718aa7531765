"""Sweep figures: a scenario that mixes a slip sweep and a slip-angle sweep gets one figure per
kind, so no panel mixes abscissas (slip and slip angle) or quantities (Fy and Rc)."""

import math
from types import SimpleNamespace

from solver.cosim.plotting import _plot_sweep, _sweep_groups


def _pt(load, slip, alpha_deg):
    a = math.radians(alpha_deg)
    return dict(load=load, Fz=load, slip=slip, slip_angle=a, vx=1.0, vy=math.tan(a), Fx=0.1 * load * slip,
                Fy=-0.02 * load * alpha_deg, Mz=0.0, My=0.0, Rc=0.0, sinkage=0.02)


def _summary():
    lon = [_pt(20e3, s, 0.0) for s in (-0.3, 0.0, 0.2)]
    lat = [_pt(20e3, 0.0, a) for a in (1.0, 5.0, 10.0)]
    return {"variants": {"longitudinal": {"mode": "mf", "points": lon},
                         "cornering": {"mode": "mf", "points": lat}}}


def test_sweep_groups_classify_each_variant():
    kinds = {(v, k) for k, v, *_ in _sweep_groups(_summary())}
    assert kinds == {("longitudinal", "slip"), ("cornering", "angle")}


def test_mixed_sweep_writes_one_figure_per_kind(tmp_path):
    paths = _plot_sweep(SimpleNamespace(name="mixed"), _summary(), tmp_path / "sweep_curves.png")
    assert [p.name for p in paths] == ["sweep_curves.png", "sweep_curves_angle.png"]
    assert all(p.parent == tmp_path and p.stat().st_size > 0 for p in paths)
