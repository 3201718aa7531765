"""The measured towed tests (seed ch. 6.4.2) with the FE as the higher-fidelity reference: where the
gap between KIMA and the measurements lies (docs/gap.md "The measured rolling tests with the FE as
reference").

On the same soil (the FE-plate-calibrated ``Soil.test_field()``, docs/fe_calibration.md) the gap of
KIMA against the measurement splits exactly into two parts, per test and channel c (towed force,
rut depth):

    c_KIMA - c_measured = (c_KIMA - c_FE) + (c_FE - c_measured)

the first what KIMA's tire/soil model lacks against the FE wheel on the FE soil, the second what the
FE soil file (and with it the plate calibration) lacks against the test field. The FE rows are the
towed runs of the calibrated FE tire (``solver/data/fe_towed_steady.csv``, docs/fe_rolling.md). Then
the named causes are addressed one at a time:

* the tire model: KIMA's tire mode by its own criterion (``mode="auto"``: rigid when the inflation
  pressure exceeds Wong's critical ground pressure, seed eq. 2.38) instead of the forced deformable
  mode -- nothing fitted;
* the soil calibration: the pressure-sinkage stiffness (k_c, k_phi scaled by one factor s) fitted
  to the FE rolling runs instead of the plates, and, separately, to the measured ruts; each
  leave-one-test-out (every test predicted by the factor fitted on the other three);
* the bow wave: KIMA rigid with s fitted to the FE ruts plus the frontal bulldozing resistance
  R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma) (Bekker's, as given by Wong;
  :func:`solver.gap.bulldozing.frontal_bulldozing_resistance`) at KIMA's held-out sinkage z --
  nothing fitted (the closed form as published); as sensitivities the Vesic bearing factors and
  a scale K_b on R_b fitted to the FE run of one test and held out on the others.

Command line: ``python -m solver.gap.fe_reference OUT [--fe FILE [--soil FILE]]`` writes ``fe_reference.csv``,
``fe_reference.md``, ``fe_reference.png`` and ``fe_reference_bowwave.png``.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from .._io import DATA_DIR, read_commented_csv
from ..errors import KimaError, KimaFileError, KimaValueError
from ..model import Soil, Tire
from .bulldozing import frontal_bulldozing_resistance

__all__ = ["FE_TABLE", "FE_COLUMNS", "FE_SOIL_DENSITY", "KB_FIT_TEST", "load_fe_towed", "kima_rows", "decompose",
           "fit_stiffness", "bow_wave", "fe_reference", "fe_campaign", "diagnose_fe_reference", "main"]

#: The shipped FE towed runs (written by ``python -m solver.fe.towed_gap``).
FE_TABLE = DATA_DIR / "fe_towed_steady.csv"
#: Columns this module needs from the FE table (SI; Fx the resisting force, > 0).
FE_COLUMNS = ("load_N", "inflation_Pa", "Fx_N", "Fz_N", "slip", "sinkage_m", "rut_m", "rut_late_m", "travel_m")

CHANNELS = ("Fx", "rut")

#: Bulk density [kg/m^3] of the FE soil files the shipped FE tables ran on (``density`` of
#: solver/data/fe/test_field_soil*.toml: the seed's measured test-field density, Table 6.6); the
#: unit weight of the bulldozing term is this times g.
FE_SOIL_DENSITY = 1742.0
_G = 9.81
#: The test (load [N], inflation [Pa]) whose FE run fits the bulldozing scale K_b of the
#: sensitivity variant; the other tests are its held-out check.
KB_FIT_TEST = (34000.0, 500000.0)


def load_fe_towed(path=None):
    """Rows of the FE towed table, validated: every :data:`FE_COLUMNS` present and finite.

    Raises
    ------
    KimaFileError
        Missing file, missing column or a non-number (the message names the file, row and field).
    """
    path = FE_TABLE if path is None else Path(path)
    rows = read_commented_csv(path)
    out = []
    for i, r in enumerate(rows, start=1):
        row = {}
        for c in FE_COLUMNS:
            if c not in r or r[c] in (None, ""):
                raise KimaFileError(f"{path}: data row {i}: column {c!r} missing")
            try:
                v = float(r[c])
            except ValueError:
                raise KimaFileError(f"{path}: data row {i}: {c}: not a number: {r[c]!r}") from None
            if not math.isfinite(v):
                raise KimaFileError(f"{path}: data row {i}: {c}: not finite")
            row[c] = v
        row.update({k: v for k, v in r.items() if k not in row})
        out.append(row)
    if not out:
        raise KimaFileError(f"{path}: no data rows")
    return out


def kima_rows(soil, mode):
    """KIMA's towed predictions of the four tests (:func:`solver.kima.rolling.repredict_rolling`), keyed
    by (load [N], inflation [Pa]): ``Fx`` resisting force [N] (> 0), ``rut`` depth [m], ``sinkage``
    [m], ``slip`` [-], and the measured ``Fx_measured``, ``rut_measured``."""
    from ..kima.rolling import repredict_rolling
    out = {}
    for r in repredict_rolling({"k": soil}, mode=mode):
        k = r["k"]
        out[(r["load_N"], r["inflation_Pa"])] = dict(Fx=-k["Fx_N"], rut=k["rut_depth_m"], sinkage=k["sinkage_m"],
                                                     slip=k["slip"], Fx_measured=-r["Fx_measured_N"],
                                                     rut_measured=r["rut_measured_m"],
                                                     Fx_seed_fe=-r["Fx_fe_seed_N"], rut_seed_fe=r["rut_fe_seed_m"])
    return out


def _fe_value(row, channel, rut="rut_late_m"):
    return row["Fx_N"] if channel == "Fx" else row[rut]


def decompose(fe, kima, rut="rut_late_m"):
    """Per test and channel: measured, FE, KIMA and the split of KIMA - measured (module docstring).

    Parameters
    ----------
    fe : list of dict
        :func:`load_fe_towed` rows.
    kima : dict
        :func:`kima_rows` of one soil and mode.
    rut : str
        FE rut column: ``rut_late_m`` (the 0.3 m of track ending 0.4 m behind the wheel centre) or ``rut_m`` (all of it).

    Returns
    -------
    list of dict
        ``load_N, inflation_Pa, channel, measured, fe, kima, total = kima - measured,
        kima_vs_fe = kima - fe, fe_vs_measured = fe - measured`` (N or m) and the same three relative to
        the measured value (``*_rel``).
    """
    out = []
    for row in fe:
        key = (row["load_N"], row["inflation_Pa"])
        if key not in kima:
            raise KimaValueError("fe", f"no KIMA prediction for load {key[0]} N, inflation {key[1]} Pa")
        k = kima[key]
        for ch in CHANNELS:
            m, f, q = k[f"{ch}_measured"], _fe_value(row, ch, rut), k[ch]
            d = dict(load_N=key[0], inflation_Pa=key[1], channel=ch, measured=m, fe=f, kima=q, total=q - m,
                     kima_vs_fe=q - f, fe_vs_measured=f - m)
            for c in ("total", "kima_vs_fe", "fe_vs_measured"):
                d[c + "_rel"] = d[c] / m
            out.append(d)
    return out


def fit_stiffness(soil, mode, targets, channel="rut", holdout=True, bounds=(0.05, 20.0)):
    """Fit one factor s on the pressure-sinkage stiffness (k_c, k_phi -> s k_c, s k_phi) of ``soil`` so
    that KIMA (``mode``) reproduces ``targets[(load, inflation)]`` of ``channel`` (``rut`` [m] or
    ``sinkage`` [m]) in the least-squares sense of the log ratio.

    Parameters
    ----------
    holdout : bool
        True: for every test the factor is fitted on the other tests and that test predicted with it.

    Returns
    -------
    dict
        ``s`` (all tests), ``pred`` {key: prediction with s}, and with ``holdout`` ``s_loo`` {key: s
        fitted without that test}, ``pred_loo`` {key: held-out prediction} and ``rows_loo`` {key: every
        channel of :func:`kima_rows` at the held-out factor}.
    """
    from scipy.optimize import minimize_scalar
    keys = sorted(targets)
    if len(keys) < 2 and holdout:
        raise KimaValueError("targets", "need at least two tests to hold one out")
    cache = {}

    def pred(ls):
        s = round(float(ls), 10)
        if s not in cache:
            sl = soil.replace(kc=soil.kc * math.exp(s), kphi=soil.kphi * math.exp(s))
            cache[s] = kima_rows(sl, mode)
        return cache[s]

    def fit(use):
        def cost(ls):
            p = pred(ls)
            return sum(math.log(max(p[k][channel], 1e-6) / targets[k]) ** 2 for k in use)
        r = minimize_scalar(cost, bounds=(math.log(bounds[0]), math.log(bounds[1])), method="bounded",
                            options={"xatol": 1e-3})
        return float(r.x)
    ls_all = fit(keys)
    out = {"s": math.exp(ls_all), "pred": {k: pred(ls_all)[k][channel] for k in keys}}
    if holdout:
        out["s_loo"], out["pred_loo"], out["rows_loo"] = {}, {}, {}
        for k in keys:
            ls = fit([j for j in keys if j != k])
            out["s_loo"][k] = math.exp(ls)
            out["pred_loo"][k] = pred(ls)[k][channel]
            out["rows_loo"][k] = dict(pred(ls)[k])
    return out


def bow_wave(soil, rows, fe_fx, density=FE_SOIL_DENSITY, kb_test=KB_FIT_TEST, fe_z=None, strength=None):
    """KIMA's towed force plus the frontal bulldozing resistance, per test.

    Parameters
    ----------
    soil : Soil
        The KIMA soil (c [Pa], phi [rad] enter R_b; the stiffness factor is already in ``rows``).
    rows : dict
        ``{(load [N], inflation [Pa]): {"Fx": force [N], "sinkage": z [m], ...}}`` of the KIMA variant
        the term is added to (here the held-out rigid rows of :func:`fit_stiffness`).
    fe_fx : dict
        FE towed force [N] per test (only ``kb_test``'s is used: the sensitivity fit of K_b).
    density : float
        Soil bulk density [kg/m^3]; gamma = density g.
    kb_test : tuple
        The test whose FE force fits K_b (R_b scaled by K_b = (Fx_FE - Fx_KIMA) / R_b there).
    fe_z : dict, optional
        The FE wheel's sinkage [m] per test (its lowest tread point): R_b also at that depth, a
        diagnostic of the depth the term acts over (an FE output, not a KIMA prediction).
    strength : tuple, optional
        ``(c [Pa], phi [rad])`` of another reading of the soil's strength for R_b (e.g. the FE soil
        file's Mohr-Coulomb c, phi) instead of the KIMA soil's.

    Returns
    -------
    dict
        ``R_b``, ``R_b_vesic`` {key: N}, ``Fx`` {key: KIMA + R_b}, ``Fx_vesic``, ``K_b`` (fitted on
        ``kb_test``), ``Fx_kb`` {key: KIMA + K_b R_b}, ``kb_test``; with ``fe_z`` also ``R_b_fe_z``,
        ``Fx_fe_z`` (KIMA + R_b at the FE's sinkage); with ``strength`` also ``R_b_strength``, ``Fx_strength``.
    """
    if not (math.isfinite(density) and density >= 0.0):
        raise KimaValueError("density", f"must be finite and >= 0 [kg/m^3]; got {density!r}")
    if kb_test not in rows or kb_test not in fe_fx:
        raise KimaValueError("kb_test", f"{kb_test} is not one of the tests {sorted(rows)}")
    gamma = density * _G
    out = {"R_b": {}, "R_b_vesic": {}, "Fx": {}, "Fx_vesic": {}, "Fx_kb": {}, "kb_test": kb_test}
    for k, r in rows.items():
        b = Tire.bridgestone_10_00_20(inflation_pressure=k[1]).b          # the tire repredict_rolling runs
        out["R_b"][k] = float(frontal_bulldozing_resistance(r["sinkage"], b, soil.c, soil.phi, gamma))
        out["R_b_vesic"][k] = float(frontal_bulldozing_resistance(r["sinkage"], b, soil.c, soil.phi, gamma,
                                                                  form="vesic"))
        out["Fx"][k] = r["Fx"] + out["R_b"][k]
        out["Fx_vesic"][k] = r["Fx"] + out["R_b_vesic"][k]
    rb = out["R_b"][kb_test]
    out["K_b"] = (fe_fx[kb_test] - rows[kb_test]["Fx"]) / rb if rb > 0 else math.nan
    for k, r in rows.items():
        out["Fx_kb"][k] = r["Fx"] + out["K_b"] * out["R_b"][k]
    if fe_z is not None:
        out["R_b_fe_z"] = {k: float(frontal_bulldozing_resistance(fe_z[k], Tire.bridgestone_10_00_20(
            inflation_pressure=k[1]).b, soil.c, soil.phi, gamma)) for k in rows}
        out["Fx_fe_z"] = {k: rows[k]["Fx"] + out["R_b_fe_z"][k] for k in rows}
    if strength is not None:
        c, phi = strength
        out["R_b_strength"] = {k: float(frontal_bulldozing_resistance(r["sinkage"], Tire.bridgestone_10_00_20(
            inflation_pressure=k[1]).b, c, phi, gamma)) for k, r in rows.items()}
        out["Fx_strength"] = {k: rows[k]["Fx"] + out["R_b_strength"][k] for k in rows}
        out["strength"] = (float(c), float(phi))
    return out


def fe_campaign(fe_paths, path):
    """Write FE towed tables as one gap campaign (the FE as "measured"): towed rows at 0.25 m/s,
    ``Fx_N`` = -FE force (resisting, docs/design.md §2 signs), ``rut_depth_m`` = the FE late rut, one
    group per table and test.

    Parameters
    ----------
    fe_paths : sequence of path
        FE towed tables (:func:`load_fe_towed`).
    path : path
        Campaign CSV to write (:mod:`solver.gap.data` format).

    Returns
    -------
    Path
    """
    path = Path(path)
    lines = ["# FE towed runs as the measurement (solver.gap.fe_reference.fe_campaign): "
             + "; ".join(Path(p).name for p in fe_paths),
             "load_N,slip,slip_angle_deg,inflation_kPa,speed_mps,towed,group,Fx_N,rut_depth_m"]
    for p in fe_paths:
        tag = Path(p).stem
        for r in load_fe_towed(p):
            lines.append(f"{r['load_N']!r},0.0,0.0,{r['inflation_Pa'] / 1e3!r},0.25,1,"
                         f"{tag}_{r['load_N'] / 1e3:.0f}kN_{r['inflation_Pa'] / 1e3:.0f}kPa,{-r['Fx_N']!r},"
                         f"{r['rut_late_m']!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


def diagnose_fe_reference(out, fe_paths, soil=None, progress=None):
    """The gap diagnosis with the FE as "measured" and KIMA rigid as the model, ``frontal_bulldozing`` offered.

    The base: KIMA ``mode="rigid"`` on ``soil`` with its stiffness scaled by the factor s fitted
    to the FE ruts (the mean FE rut per test over ``fe_paths``, :func:`fit_stiffness` without hold-out);
    no nuisance re-fitted, 3 % noise level (as the measured real case, docs/gap.md); the registry's
    candidates plus :class:`~solver.gap.candidates.FrontalBulldozing` (not registered).

    Returns
    -------
    dict
        ``report`` (:func:`solver.gap.report.write_report`), ``s``, ``campaign`` (path).
    """
    from ..model import ModelConfig
    from .base import KimaBase
    from .candidates import FrontalBulldozing
    from .data import load_campaign
    from .diagnose import GapConfig, diagnose
    from .report import write_report
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    soil = Soil.test_field() if soil is None else soil
    ruts = {}
    for p in fe_paths:
        for r in load_fe_towed(p):
            ruts.setdefault((r["load_N"], r["inflation_Pa"]), []).append(r["rut_late_m"])
    fit = fit_stiffness(soil, "rigid", {k: float(np.mean(v)) for k, v in ruts.items()}, holdout=False)
    base = KimaBase(soil=soil.replace(kc=soil.kc * fit["s"], kphi=soil.kphi * fit["s"]),
                    config=ModelConfig(mode="rigid"))
    camp_path = fe_campaign(fe_paths, out / "fe_campaign.csv")
    an = diagnose(load_campaign(camp_path), base, GapConfig(recalibrate=(), noise_frac=0.03), progress=progress,
                  extra_candidates=[FrontalBulldozing()])
    return {"report": write_report(an, out), "s": fit["s"], "campaign": camp_path}


def _err(pred, ref):
    return {k: pred[k] / ref[k] - 1.0 for k in ref}


def fe_reference(out, fe_path=None, soil=None, rut="rut_late_m", density=FE_SOIL_DENSITY, bulldozing_strength=None):
    """The decomposition, the addressed causes and their held-out results; CSV, markdown and PNG.

    Parameters
    ----------
    density : float
        Bulk density [kg/m^3] of the FE soil (the unit weight of the bulldozing term, :func:`bow_wave`).
    bulldozing_strength : tuple, optional
        ``(c [Pa], phi [rad])`` for a second bulldozing column (``*_bulldozing_strength``), e.g. the FE
        soil file's Mohr-Coulomb strength; default None: only the KIMA soil's c, phi.

    Returns
    -------
    dict
        ``rows`` (one per test and channel with every variant), ``summary`` (mean |relative error|
        per variant and channel), ``fits`` (the stiffness factors), ``bow_wave`` (:func:`bow_wave`),
        paths ``csv``, ``md``, ``png``, ``png_bowwave``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    soil = Soil.test_field() if soil is None else soil
    fe = load_fe_towed(fe_path)
    keys = [(r["load_N"], r["inflation_Pa"]) for r in fe]
    k_def, k_auto = kima_rows(soil, "deformable"), kima_rows(soil, "auto")
    fe_rut = {(r["load_N"], r["inflation_Pa"]): r[rut] for r in fe}
    meas_rut = {k: k_def[k]["rut_measured"] for k in keys}
    k_rigid = kima_rows(soil, "rigid")
    # which mode eq. 2.38 chose, per test (auto equals one of the two forced modes)
    auto_mode = {k: ("rigid" if math.isclose(k_auto[k]["sinkage"], k_rigid[k]["sinkage"], rel_tol=1e-9)
                     else "deformable") for k in keys}
    # the stiffness factor is fitted in the rigid mode: the mode is a switch of eq. 2.38 whose threshold
    # moves with the stiffness, so the auto mode's rut jumps with s (not a least-squares problem)
    fit_fe = fit_stiffness(soil, "rigid", fe_rut)
    fit_meas = fit_stiffness(soil, "rigid", meas_rut)
    # the bow wave: R_b at KIMA's held-out rigid sinkage (s fitted to the FE ruts without that test)
    bw = bow_wave(soil, fit_fe["rows_loo"], {(r["load_N"], r["inflation_Pa"]): r["Fx_N"] for r in fe}, density,
                  fe_z={(r["load_N"], r["inflation_Pa"]): r["sinkage_m"] for r in fe}, strength=bulldozing_strength)
    sink = [dict(load_N=k[0], inflation_Pa=k[1], fe=r["sinkage_m"], kima=k_def[k]["sinkage"],
                 kima_auto=k_auto[k]["sinkage"], eq_2_22_fe_fz=r.get("rigid_wheel_sinkage_m", math.nan))
            for k, r in zip(keys, fe)]
    rows = []
    for d_def, d_auto in zip(decompose(fe, k_def, rut), decompose(fe, k_auto, rut)):
        key = (d_def["load_N"], d_def["inflation_Pa"])
        row = dict(d_def)
        row["fe_status"] = next(r.get("status", "") for r in fe if (r["load_N"], r["inflation_Pa"]) == key)
        row["kima_auto"] = d_auto["kima"]
        row["auto_mode"] = auto_mode[key]
        row["auto_vs_fe"] = d_auto["kima_vs_fe"]
        row["kima_rigid_fe_fit_loo"] = fit_fe["rows_loo"][key][d_def["channel"]]
        row["kima_rigid_meas_fit_loo"] = fit_meas["rows_loo"][key][d_def["channel"]]
        # the bulldozing term acts on the force only (the rut is the rigid one's)
        fx = d_def["channel"] == "Fx"
        row["bulldozing_N"] = bw["R_b"][key] if fx else 0.0
        row["kima_rigid_fe_fit_loo_bulldozing"] = bw["Fx"][key] if fx else row["kima_rigid_fe_fit_loo"]
        row["kima_rigid_fe_fit_loo_bulldozing_vesic"] = bw["Fx_vesic"][key] if fx else row["kima_rigid_fe_fit_loo"]
        row["kima_rigid_fe_fit_loo_bulldozing_kb"] = bw["Fx_kb"][key] if fx else row["kima_rigid_fe_fit_loo"]
        row["bulldozing_fe_z_N"] = bw["R_b_fe_z"][key] if fx else 0.0
        row["kima_rigid_fe_fit_loo_bulldozing_fe_z"] = bw["Fx_fe_z"][key] if fx else row["kima_rigid_fe_fit_loo"]
        if bulldozing_strength is not None:
            row["kima_rigid_fe_fit_loo_bulldozing_strength"] = (bw["Fx_strength"][key] if fx
                                                                else row["kima_rigid_fe_fit_loo"])
        row["fe_sinkage_m"] = next(r["sinkage_m"] for r in fe if (r["load_N"], r["inflation_Pa"]) == key)
        row["kima_rigid_sinkage_loo"] = fit_fe["rows_loo"][key]["sinkage"]
        rows.append(row)
    summary = {}
    for ch in CHANNELS:
        sel = [r for r in rows if r["channel"] == ch]
        s = {"FE vs measured": np.mean([abs(r["fe"] / r["measured"] - 1) for r in sel]),
             "KIMA deformable vs measured": np.mean([abs(r["kima"] / r["measured"] - 1) for r in sel]),
             "KIMA deformable vs FE": np.mean([abs(r["kima"] / r["fe"] - 1) for r in sel]),
             "KIMA auto vs FE": np.mean([abs(r["kima_auto"] / r["fe"] - 1) for r in sel]),
             "KIMA auto vs measured": np.mean([abs(r["kima_auto"] / r["measured"] - 1) for r in sel])}
        s["KIMA rigid, s fitted to FE ruts (held out) vs FE"] = np.mean(
            [abs(r["kima_rigid_fe_fit_loo"] / r["fe"] - 1) for r in sel])
        s["KIMA rigid, s fitted to FE ruts (held out) vs measured"] = np.mean(
            [abs(r["kima_rigid_fe_fit_loo"] / r["measured"] - 1) for r in sel])
        s["KIMA rigid, s fitted to measured ruts (held out) vs measured"] = np.mean(
            [abs(r["kima_rigid_meas_fit_loo"] / r["measured"] - 1) for r in sel])
        for ref in ("fe", "measured"):
            name = "FE" if ref == "fe" else "measured"
            s[f"KIMA rigid (s fitted to FE ruts, held out) + frontal bulldozing (Wong, nothing fitted) vs {name}"] = \
                np.mean([abs(r["kima_rigid_fe_fit_loo_bulldozing"] / r[ref] - 1) for r in sel])
        s["KIMA rigid + frontal bulldozing, Vesic factors vs FE"] = np.mean(
            [abs(r["kima_rigid_fe_fit_loo_bulldozing_vesic"] / r["fe"] - 1) for r in sel])
        s["KIMA rigid + frontal bulldozing at the FE's sinkage (diagnostic) vs FE"] = np.mean(
            [abs(r["kima_rigid_fe_fit_loo_bulldozing_fe_z"] / r["fe"] - 1) for r in sel])
        if bulldozing_strength is not None:
            cs, ps = bulldozing_strength
            for ref in ("fe", "measured"):
                name = "FE" if ref == "fe" else "measured"
                s[f"KIMA rigid + frontal bulldozing with c = {cs / 1e3:.3g} kPa, phi = {math.degrees(ps):.3g} deg "
                  f"vs {name}"] = np.mean([abs(r["kima_rigid_fe_fit_loo_bulldozing_strength"] / r[ref] - 1)
                                           for r in sel])
        held = [r for r in sel if (r["load_N"], r["inflation_Pa"]) != bw["kb_test"]]
        for ref in ("fe", "measured"):
            name = "FE" if ref == "fe" else "measured"
            s[f"KIMA rigid + K_b x bulldozing, K_b fitted on one FE run (the other three) vs {name}"] = np.mean(
                [abs(r["kima_rigid_fe_fit_loo_bulldozing_kb"] / r[ref] - 1) for r in held])
        summary[ch] = {k: float(v) for k, v in s.items()}
    cols = list(rows[0])
    for r in rows[1:]:
        cols += [c for c in r if c not in cols]
    csv = out / "fe_reference.csv"
    with open(csv, "w") as fh:
        fh.write("# KIMA - measured = (KIMA - FE) + (FE - measured), per towed test and channel (Fx [N] resisting, "
                 f"rut [m], FE rut column {rut}); solver.gap.fe_reference\n")
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(str(r.get(c, "")) for c in cols) + "\n")
    md = out / "fe_reference.md"
    md.write_text(_markdown(rows, summary, fit_fe, fit_meas, sink) + _markdown_bowwave(rows, summary, bw))
    png = out / "fe_reference.png"
    _plot(rows, fit_fe, fit_meas, png)
    png_bw = out / "fe_reference_bowwave.png"
    _plot_bowwave(rows, bw, png_bw)
    return {"rows": rows, "summary": summary, "fits": {"fe": fit_fe, "measured": fit_meas}, "sinkage": sink,
            "bow_wave": bw, "csv": csv, "md": md, "png": png, "png_bowwave": png_bw}


def _markdown(rows, summary, fit_fe, fit_meas, sink):
    lines = ["| test | channel | measured | FE | KIMA deformable | KIMA − measured | = KIMA − FE | + FE − measured "
             "| KIMA auto (eq. 2.38) | KIMA rigid, s fitted to the FE ruts (held out) | KIMA rigid, s fitted to the measured ruts (held out) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        sc, u = (1e-3, "kN") if r["channel"] == "Fx" else (1e3, "mm")
        f = (lambda v: f"{v * sc:.2f}") if r["channel"] == "Fx" else (lambda v: f"{v * sc:.1f}")
        extra = f"{f(r['kima_rigid_fe_fit_loo'])} | {f(r['kima_rigid_meas_fit_loo'])}"
        lines.append(f"| {r['load_N'] / 1e3:.0f} kN, {r['inflation_Pa'] / 1e3:.0f} kPa | {r['channel']} [{u}] | "
                     f"{f(r['measured'])} | {f(r['fe'])} | {f(r['kima'])} | {100 * r['total_rel']:+.0f} % | "
                     f"{100 * r['kima_vs_fe_rel']:+.0f} % | {100 * r['fe_vs_measured_rel']:+.0f} % | "
                     f"{f(r['kima_auto'])} | {extra} |")
    lines.append("")
    lines.append("| test | sinkage: FE | KIMA deformable | KIMA auto (eq. 2.38) |")
    lines.append("|---|---|---|---|")
    for r in sink:
        lines.append(f"| {r['load_N'] / 1e3:.0f} kN, {r['inflation_Pa'] / 1e3:.0f} kPa | {1e3 * r['fe']:.1f} mm | "
                     f"{1e3 * r['kima']:.1f} mm | {1e3 * r['kima_auto']:.1f} mm |")
    lines.append("")
    lines.append(f"Stiffness factor s on (k_c, k_phi), KIMA rigid: fitted to the FE ruts {fit_fe['s']:.3g} "
                 f"(held out {min(fit_fe['s_loo'].values()):.3g}…{max(fit_fe['s_loo'].values()):.3g}); "
                 f"fitted to the measured ruts {fit_meas['s']:.3g} "
                 f"(held out {min(fit_meas['s_loo'].values()):.3g}…{max(fit_meas['s_loo'].values()):.3g}).")
    lines.append("")
    lines.append("| mean abs. relative error | Fx | rut |")
    lines.append("|---|---|---|")
    for k in summary["rut"]:
        lines.append(f"| {k} | {100 * summary['Fx'][k]:.0f} % | {100 * summary['rut'][k]:.0f} % |")
    return "\n".join(lines) + "\n"


def _markdown_bowwave(rows, summary, bw):
    kt = bw["kb_test"]
    lines = ["", "With the bow wave: KIMA rigid (s fitted to the FE ruts, held out) + the frontal bulldozing "
             "resistance R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma) (Bekker, as given by Wong; Terzaghi's "
             "factors) at KIMA's held-out sinkage z; nothing fitted. Sensitivities: Vesic's factors; R_b scaled by "
             f"K_b = {bw['K_b']:.3g} fitted on the FE run at {kt[0] / 1e3:.0f} kN, {kt[1] / 1e3:.0f} kPa.", "",
             "| test | z (KIMA rigid) | R_b (Wong) | FE − KIMA rigid | Fx: measured | FE | KIMA rigid | + R_b | vs FE "
             "| vs measured | + R_b (Vesic) | + K_b R_b | z (FE) | + R_b at z (FE) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    extra = "strength" in bw
    if extra:
        lines[-2] += f" + R_b (c = {bw['strength'][0] / 1e3:.3g} kPa, φ = {math.degrees(bw['strength'][1]):.3g}°) |"
        lines[-1] += "---|"
    for r in rows:
        if r["channel"] != "Fx":
            continue
        k = (r["load_N"], r["inflation_Pa"])
        q = r["kima_rigid_fe_fit_loo_bulldozing"]
        lines.append(f"| {k[0] / 1e3:.0f} kN, {k[1] / 1e3:.0f} kPa{' (K_b fit)' if k == kt else ''} | "
                     f"{1e3 * r['kima_rigid_sinkage_loo']:.1f} mm | {1e-3 * r['bulldozing_N']:.2f} kN | "
                     f"{1e-3 * (r['fe'] - r['kima_rigid_fe_fit_loo']):.2f} kN | {1e-3 * r['measured']:.2f} | "
                     f"{1e-3 * r['fe']:.2f} | {1e-3 * r['kima_rigid_fe_fit_loo']:.2f} | {1e-3 * q:.2f} | "
                     f"{100 * (q / r['fe'] - 1):+.0f} % | {100 * (q / r['measured'] - 1):+.0f} % | "
                     f"{1e-3 * r['kima_rigid_fe_fit_loo_bulldozing_vesic']:.2f} | "
                     f"{1e-3 * r['kima_rigid_fe_fit_loo_bulldozing_kb']:.2f} | {1e3 * r['fe_sinkage_m']:.1f} mm | "
                     f"{1e-3 * r['kima_rigid_fe_fit_loo_bulldozing_fe_z']:.2f} |"
                     + (f" {1e-3 * r['kima_rigid_fe_fit_loo_bulldozing_strength']:.2f} |" if extra else ""))
    before = summary["Fx"]["KIMA rigid, s fitted to FE ruts (held out) vs FE"]
    after = summary["Fx"]["KIMA rigid (s fitted to FE ruts, held out) + frontal bulldozing (Wong, nothing fitted) vs FE"]
    lines += ["", f"Force error of KIMA rigid (s fitted to the FE ruts, held out) vs FE: {100 * before:.0f} % -> "
                  f"{100 * after:.0f} % with the bulldozing term (mean |relative error|; the rut is unchanged)."]
    return "\n".join(lines) + "\n"


def _save(fig, png):
    """Lay out, write and close a figure (the ending of every plot here)."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _plot_bowwave(rows, bw, png):
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sel = [r for r in rows if r["channel"] == "Fx"]
    lab = [f"{r['load_N'] / 1e3:.0f} kN\n{r['inflation_Pa'] / 1e3:.0f} kPa" for r in sel]
    x = np.arange(len(sel))
    fig, ax = plt.subplots(1, 2, figsize=(14, 5))
    a = ax[0]
    w = 0.2
    rig = np.array([1e-3 * r["kima_rigid_fe_fit_loo"] for r in sel])
    rb = np.array([1e-3 * r["bulldozing_N"] for r in sel])
    a.bar(x - 1.5 * w, [1e-3 * r["measured"] for r in sel], w, color="0.35", label="measured")
    a.bar(x - 0.5 * w, [1e-3 * r["fe"] for r in sel], w, color="tab:orange", label="FE (calibrated tire)")
    a.bar(x + 0.5 * w, rig, w, color="tab:purple", label="KIMA rigid, s fitted to FE ruts, held out")
    a.bar(x + 0.5 * w, rb, w, bottom=rig, color="tab:olive", label="+ frontal bulldozing R_b (Wong, nothing fitted)")
    a.bar(x + 1.5 * w, [1e-3 * r["kima_rigid_fe_fit_loo_bulldozing_kb"] for r in sel], w, color="tab:cyan",
          label=f"KIMA rigid + K_b R_b, K_b = {bw['K_b']:.2f} fitted on {bw['kb_test'][0] / 1e3:.0f} kN / "
                f"{bw['kb_test'][1] / 1e3:.0f} kPa")
    top = max(max(1e-3 * r["fe"], 1e-3 * r["measured"], 1e-3 * r["kima_rigid_fe_fit_loo_bulldozing_kb"]) for r in sel)
    a.set_xticks(x, lab)
    a.set_ylabel("towed (resisting) force [kN]")
    a.set_ylim(0, 1.5 * top)
    a.grid(alpha=0.3, axis="y")
    a.legend(fontsize=8, loc="upper left")
    a.set_title("towed force: KIMA rigid with and without the bow-wave term", fontsize=10)
    a = ax[1]
    miss = np.array([1e-3 * (r["fe"] - r["kima_rigid_fe_fit_loo"]) for r in sel])
    rbv = np.array([1e-3 * (r["kima_rigid_fe_fit_loo_bulldozing_vesic"] - r["kima_rigid_fe_fit_loo"]) for r in sel])
    rbf = np.array([1e-3 * r["bulldozing_fe_z_N"] for r in sel])
    a.bar(x - 1.5 * w, miss, w, color="tab:orange", label="FE − KIMA rigid (the force KIMA lacks)")
    a.bar(x - 0.5 * w, rb, w, color="tab:olive", label="R_b at KIMA's sinkage, Wong (Terzaghi's factors)")
    a.bar(x + 0.5 * w, rbv, w, color="tab:green", label="R_b at KIMA's sinkage, Vesic's factors")
    a.bar(x + 1.5 * w, rbf, w, color="none", edgecolor="tab:red", hatch="//",
          label="R_b (Wong) at the FE's sinkage (diagnostic: an FE output)")
    a.set_xticks(x, [f"{r['load_N'] / 1e3:.0f} kN, {r['inflation_Pa'] / 1e3:.0f} kPa\nz: KIMA "
                     f"{1e3 * r['kima_rigid_sinkage_loo']:.0f}, FE {1e3 * r['fe_sinkage_m']:.0f} mm" for r in sel],
                 fontsize=8)
    a.set_ylabel("force [kN]")
    a.set_ylim(0, 1.5 * max(miss.max(), rbf.max(), rb.max()))
    a.grid(alpha=0.3, axis="y")
    a.legend(fontsize=8, loc="upper left")
    a.set_title("the missing force and the bulldozing term", fontsize=10)
    fig.suptitle("seed ch. 6.4.2 towed tests, FE as reference: the frontal bulldozing (bow-wave) resistance "
                 "R_b = b (0.67 c z K_pc + 0.5 z² γ K_pγ) added to KIMA rigid", fontsize=10)
    _save(fig, png)


def _plot(rows, fit_fe, fit_meas, png):
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(16, 5))
    for a, ch, sc, unit in ((ax[0], "Fx", 1e-3, "towed (resisting) force [kN]"), (ax[1], "rut", 1e3, "rut depth [mm]")):
        sel = [r for r in rows if r["channel"] == ch]
        lab = [f"{r['load_N'] / 1e3:.0f} kN\n{r['inflation_Pa'] / 1e3:.0f} kPa" for r in sel]
        series = [("measured", "measured"), ("FE (calibrated tire)", "fe"), ("KIMA deformable", "kima"),
                  ("KIMA auto (eq. 2.38)", "kima_auto")]
        series += [("KIMA rigid, s fitted to FE ruts, held out", "kima_rigid_fe_fit_loo"),
                   ("KIMA rigid, s fitted to measured ruts, held out", "kima_rigid_meas_fit_loo")]
        if ch == "Fx":
            series.append(("KIMA rigid (FE-rut s) + frontal bulldozing (Wong)", "kima_rigid_fe_fit_loo_bulldozing"))
        w = 0.8 / len(series)
        x = np.arange(len(sel))
        top = 0.0
        for j, (name, key) in enumerate(series):
            vals = [sc * r[key] for r in sel]
            top = max(top, max(vals))
            a.bar(x + (j - (len(series) - 1) / 2) * w, vals, w, label=name)
        a.set_xticks(x, lab)
        a.set_ylabel(unit)
        a.set_ylim(0, 1.45 * top)                       # room for the legend above the bars
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=7, ncol=2, loc="upper left")
    # the split of KIMA (deformable) - measured, relative to the measured value
    sel = rows
    lab = [f"{r['channel']} {r['load_N'] / 1e3:.0f}/{r['inflation_Pa'] / 1e3:.0f}" for r in sel]
    x = np.arange(len(sel))
    a = ax[2]
    kf = np.array([100 * r["kima_vs_fe_rel"] for r in sel])
    fm = np.array([100 * r["fe_vs_measured_rel"] for r in sel])
    a.bar(x - 0.2, kf, 0.4, label="KIMA deformable − FE (KIMA's tire/soil model)")
    a.bar(x + 0.2, fm, 0.4, label="FE − measured (the FE soil calibration)")
    a.plot(x, kf + fm, "k_", ms=18, mew=2, label="sum = KIMA − measured")
    a.axhline(0, color="k", lw=0.8)
    a.set_xticks(x, lab, rotation=45, ha="right", fontsize=8)
    a.set_ylabel("relative to the measured value [%]")
    a.set_ylim(min(kf.min(), fm.min(), 0.0) - 90.0, max(kf.max(), fm.max(), 0.0) + 20.0)   # legend room below
    a.grid(alpha=0.3, axis="y")
    a.legend(fontsize=7, loc="lower right")
    fig.suptitle("seed ch. 6.4.2 towed tests: KIMA − measured = (KIMA − FE) + (FE − measured), FE-plate-calibrated "
                 f"soil; stiffness factor s fitted to FE {fit_fe['s']:.2g}, to measured {fit_meas['s']:.2g}"
                 + ("; FE rows marked 'estimate' in the table are transferred from shorter runs"
                    if any(r.get("fe_status") == "estimate" for r in rows) else ""), fontsize=9)
    _save(fig, png)


def main(argv=None):
    """``python -m solver.gap.fe_reference OUT [--fe FILE [--soil FILE]] [--rut rut_late_m|rut_m]
    [--bulldozing-strength C_PA PHI_DEG] [--diagnose FE_TABLE ...]``."""
    ap = argparse.ArgumentParser(prog="python -m solver.gap.fe_reference",
                                 description="The measured towed tests with the FE as reference: KIMA - measured "
                                             "split into KIMA - FE and FE - measured; CSV, markdown, PNG.")
    ap.add_argument("out", help="output folder")
    ap.add_argument("--fe", default=None, help="FE towed table (default: the shipped solver/data/fe_towed_steady.csv)")
    ap.add_argument("--soil", default=None, metavar="FILE",
                    help="KIMA soil file calibrated on the FE soil of --fe (default: the test_field preset, the "
                         "FE plates of test_field_soil.toml, which the shipped FE table used)")
    ap.add_argument("--bulldozing-strength", nargs=2, type=float, default=None, metavar=("C_PA", "PHI_DEG"),
                    help="a second reading of the soil strength for the bulldozing term (e.g. the FE soil file's "
                         "Mohr-Coulomb c [Pa] and phi [deg]); default: only the KIMA soil's c, phi")
    ap.add_argument("--diagnose", nargs="+", default=None, metavar="FE_TABLE",
                    help="also run the gap diagnosis with these FE towed tables (pooled) as the measurement and KIMA "
                         "rigid (s fitted to their ruts) as the model, frontal_bulldozing offered; writes OUT/diagnosis/")
    ap.add_argument("--rut", choices=("rut_late_m", "rut_m"), default="rut_late_m",
                    help="FE rut column: the 0.3 m of track ending 0.4 m behind the centre (default) or all of the passed track")
    args = ap.parse_args(argv)
    try:
        print("KIMA against the FE towed runs and the measurements ...", file=sys.stderr)
        strength = None
        if args.bulldozing_strength is not None:
            c, phi = args.bulldozing_strength
            strength = (c, math.radians(phi))
        r = fe_reference(args.out, args.fe, soil=None if args.soil is None else Soil.from_toml(args.soil),
                         rut=args.rut, bulldozing_strength=strength)
        if args.diagnose:
            print("gap diagnosis with the FE as the measurement ...", file=sys.stderr)
            d = diagnose_fe_reference(Path(args.out) / "diagnosis", args.diagnose, soil=None if args.soil is None
                                      else Soil.from_toml(args.soil), progress=lambda m: print(m, file=sys.stderr))
    except KimaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(r["md"].read_text())
    if args.diagnose:
        print(f"\nDiagnosis (FE as measured, KIMA rigid with s = {d['s']:.3g}): "
              f"{(Path(args.out) / 'diagnosis' / 'report.md').read_text().splitlines()[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
