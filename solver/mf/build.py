"""Build MF tables from sweeps (KIMA, FE or measured), report the fits, plot data vs fit.

The data model is :class:`SweepData` (one steady operating point per entry,
SI).  :func:`fit_table` groups it into nodes (inflation, load) and fits, per
node: fx vs slip (pure slip, slip angle 0), fy and mz vs slip angle (pure
cornering, slip 0), the combined-slip weighting of each quantity (points
with both slips non-zero) and the local vertical laws (pure-rolling points).
"""

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import csv_number
from ..errors import KimaFileError, KimaValueError
from .fitting import fit_mf, fit_power_law, fit_weighting
from .table import MFTable

__all__ = ["SweepData", "FitOptions", "fit_table", "kima_sweep_data", "compare_kima", "plot_fits",
           "CSV_COLUMNS"]

#: docs/design.md §8 columns read by :meth:`SweepData.from_csv` (deflection_m is an extension)
CSV_COLUMNS = ("load_N", "slip", "slip_angle_deg", "inflation_kPa", "Fx_N", "Fy_N", "Mz_Nm",
               "sinkage_m", "deflection_m")


@dataclass
class SweepData:
    """Steady operating points and their forces (SI; arrays of equal length).

    Attributes
    ----------
    load : ndarray
        Wheel load Fz [N].
    slip : ndarray
        Longitudinal slip [-].
    slip_angle : ndarray
        Slip angle [rad].
    inflation : ndarray
        Inflation pressure [Pa].
    Fx, Fy : ndarray or None
        Forces [N] (None: not measured, no fx / fy rows: a partial table).
    Mz : ndarray or None
        Moment about z [N m] (None: not measured, no mz rows).
    sinkage : ndarray or None
        Soil sinkage [m] (None: not measured, no vertical law: a partial table).
    deflection : ndarray
        Tire deflection [m] (total penetration = deflection + sinkage).
    """

    load: np.ndarray
    slip: np.ndarray
    slip_angle: np.ndarray
    inflation: np.ndarray
    Fx: np.ndarray
    Fy: np.ndarray
    Mz: object
    sinkage: np.ndarray
    deflection: np.ndarray

    def __post_init__(self):
        n = np.asarray(self.load).size
        for name in ("load", "slip", "slip_angle", "inflation", "Fx", "Fy", "Mz", "sinkage", "deflection"):
            v = getattr(self, name)
            if v is None:
                continue
            v = np.asarray(v, float).ravel()
            if v.size != n:
                raise KimaValueError(name, f"has {v.size} values, load has {n}")
            if not np.all(np.isfinite(v)):
                raise KimaValueError(name, f"non-finite value at index {int(np.argmax(~np.isfinite(v)))}")
            setattr(self, name, v)
        if self.Fx is None and self.Fy is None and self.Mz is None:
            raise KimaValueError("Fx", "no force channel: give at least one of Fx, Fy, Mz")
        if np.any(self.load <= 0):
            raise KimaValueError("load", "must be > 0 N")
        if np.any(np.abs(self.slip) > 1):
            raise KimaValueError("slip", "must be in [-1, 1]")

    @classmethod
    def from_csv(cls, path, inflation=None, tire=None):
        """Read a campaign CSV (docs/design.md §8) (load_N, slip, slip_angle_deg, inflation_kPa, Fx_N, Fy_N, Mz_Nm, sinkage_m).

        Parameters
        ----------
        path : str or Path or sequence of them
            The file(s), concatenated.  Required columns: load_N, slip, slip_angle_deg and at
            least one of the force channels Fx_N, Fy_N, Mz_Nm; optional sinkage_m (for the
            vertical law), inflation_kPa, deflection_m (other campaign columns such as
            speed_mps, group are ignored; docs/mf.md).  Several files may carry different
            channels: a channel missing in one file must be missing in all, or the file is refused.
        inflation : float, optional
            Inflation [Pa] for files without ``inflation_kPa``.
        tire : Tire, optional
            Gives deflection = load / Kt (eq. 4.17, static) if the file has no
            ``deflection_m``; without it the deflection is taken as 0 (rigid).

        Returns
        -------
        SweepData
        """
        if isinstance(path, (list, tuple)):
            parts = [cls.from_csv(p, inflation=inflation, tire=tire) for p in path]
            return cls._concat(parts, path)
        path = Path(path)
        if not path.is_file():
            raise KimaFileError(f"{path}: file not found")
        try:
            with open(path, newline="", encoding="utf-8-sig") as fh:
                lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
        except UnicodeDecodeError as exc:
            raise KimaFileError(f"{path}: not a text CSV file ({exc.reason} at byte {exc.start})") from None
        if not lines:
            raise KimaFileError(f"{path}: empty file")
        rows = list(csv.DictReader(lines))
        header = [h.strip() for h in csv.reader([lines[0]]).__next__()]
        for c in ("load_N", "slip", "slip_angle_deg"):
            if c not in header:
                raise KimaFileError(f"{path}: required column {c!r} missing (have {header})")
        if not {"Fx_N", "Fy_N", "Mz_Nm"} & set(header):
            raise KimaFileError(f"{path}: no force channel: give at least one of the columns Fx_N, Fy_N, "
                                f"Mz_Nm (have {header})")
        if "inflation_kPa" not in header and inflation is None:
            raise KimaFileError(f"{path}: no 'inflation_kPa' column; give the inflation (--inflation)")
        cols = {c: [] for c in CSV_COLUMNS}
        for i, r in enumerate(rows):
            for c in CSV_COLUMNS:
                if c not in header:
                    continue
                cols[c].append(csv_number(r.get(c), f"{path}: data row {i + 1}, column {c!r}"))
        load = np.array(cols["load_N"])
        p = np.array(cols["inflation_kPa"]) * 1e3 if "inflation_kPa" in header else np.full(load.size, float(inflation))
        if "deflection_m" in header:
            defl = np.array(cols["deflection_m"])
        elif tire is not None:
            defl = np.minimum(load / tire.Kt, tire.max_deflection)
        else:
            defl = np.zeros(load.size)
        col = lambda c: np.array(cols[c]) if c in header else None  # noqa: E731
        return cls(load=load, slip=np.array(cols["slip"]), slip_angle=np.radians(cols["slip_angle_deg"]),
                   inflation=p, Fx=col("Fx_N"), Fy=col("Fy_N"), Mz=col("Mz_Nm"),
                   sinkage=col("sinkage_m"), deflection=defl)

    @classmethod
    def _concat(cls, parts, paths):
        """One SweepData of several files' points; every file must have the same channels."""
        kw = {}
        for name in ("load", "slip", "slip_angle", "inflation", "Fx", "Fy", "Mz", "sinkage", "deflection"):
            vals = [getattr(d, name) for d in parts]
            have = [v is not None for v in vals]
            if any(have) and not all(have):
                raise KimaFileError(f"{', '.join(map(str, paths))}: channel {name!r} is in some files only; "
                                    f"fit files with different channels separately")
            kw[name] = np.concatenate(vals) if all(have) else None
        return cls(**kw)

    @property
    def channels(self):
        """The force channels present: a subset of ``("fx", "fy", "mz")``."""
        return tuple(q for q, v in (("fx", self.Fx), ("fy", self.Fy), ("mz", self.Mz)) if v is not None)


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`fit_table`.

    Parameters
    ----------
    fx_model : str
        Fit model of fx (``"4.23a"``: eq. 4.23 with MF 5.2's curvature asymmetry).
    fy_model, mz_model : str
        Fit models of fy and mz (``"4.23-odd"``; ``"5.20"`` for bulldozing).
    n_starts : int
        Starts per fit.
    seed : int
        Random seed of the starts.
    combined : bool
        Fit the weighting functions (else G = 1).
    C_max, E_max : float
        Bounds of the MF shape and curvature factors (see :func:`solver.mf.fit_mf`).
    """

    fx_model: str = "4.23a"
    fy_model: str = "4.23-odd"
    mz_model: str = "4.23-odd"
    n_starts: int = 8
    seed: int = 0
    combined: bool = True
    C_max: float = 2.0
    E_max: float = 1.0


def _key(v):
    return float(f"{v:.9g}")


def _local_slopes(lnx, lny):
    """d ln y / d ln x at every point (second-order finite differences; secant for 2 points)."""
    if lnx.size == 1:
        return None
    if lnx.size == 2:
        s = (lny[1] - lny[0]) / (lnx[1] - lnx[0])
        return np.array([s, s])
    return np.gradient(lny, lnx, edge_order=2)


def fit_table(data, source="kima", options=None, progress=False):
    """Fit an MF table to sweep data.

    Parameters
    ----------
    data : SweepData
        Operating points; nodes are the (inflation, load) pairs that have a
        pure-slip sweep (slip angle 0, at least 4 slips), or, without an Fx
        channel, a pure-cornering sweep (slip 0, at least 4 angles).  Only the
        channels present are fitted; without Fx, Fy or sinkage the table is
        partial (``MFTable.missing``) and records the fits without being evaluable.
    source : str
        Source label of the rows (``kima``, ``fe``, ``measured``).
    options : FitOptions, optional
        Fit options.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    table : MFTable
        The table (validated).
    report : list of dict
        One entry per fit: source, inflation_Pa, load_N, quantity, kind
        (``pure``, ``weighting``, ``vertical_total``, ``vertical_soil``),
        model, r2, rmse, max_abs, n; the pure fits also coef, ci95 (95 % half widths),
        cond (scaled-Jacobian condition number) and at_bound (see :class:`solver.mf.MFFit`).
    """
    options = options or FitOptions()
    P = np.array([_key(v) for v in data.inflation])
    L = np.array([_key(v) for v in data.load])
    pure_x = np.abs(data.slip_angle) < 1e-12
    pure_y = np.abs(data.slip) < 1e-12
    comb = ~pure_x & ~pure_y
    # a node is an (inflation, load) with a pure sweep of a channel present: slip (fx) or angle (fy, mz)
    sweeps = pure_x if data.Fx is not None else pure_y
    nodes = sorted({(p, l) for p, l in zip(P, L) if np.sum(sweeps & (P == p) & (L == l)) >= 4})
    if not nodes:
        what = "pure-slip sweep (slip angle 0, >= 4 slips)" if data.Fx is not None else \
            "pure-cornering sweep (slip 0, >= 4 slip angles)"
        raise KimaValueError("data", f"no (inflation, load) has a {what}")
    records, report = [], []
    it = nodes
    if progress:
        from tqdm import tqdm
        it = tqdm(nodes, desc="MF fits", unit="node")
    vert = {}
    # no sinkage channel: no vertical law (a partial table, law columns left blank)
    nan_law = dict(a_total=math.nan, n_total=math.nan, a_soil=math.nan, n_soil=math.nan)
    for p in sorted({n[0] for n in nodes}) if data.sinkage is not None else ():
        roll = pure_x & pure_y & (P == p)
        if not roll.any():
            raise KimaValueError("data", f"inflation {p} Pa: no pure-rolling point (slip 0, slip angle 0) "
                                         "for the vertical law")
        ls = np.array(sorted(set(L[roll])))
        d = np.array([np.mean((data.sinkage + data.deflection)[roll & (L == l)]) for l in ls])
        z = np.array([np.mean(data.sinkage[roll & (L == l)]) for l in ls])
        if np.any(d <= 0) or np.any(z <= 0):
            raise KimaValueError("sinkage", f"inflation {p} Pa: sinkage must be > 0 at the rolling points")
        nd = _local_slopes(np.log(d), np.log(ls))
        nz = _local_slopes(np.log(z), np.log(ls))
        if nd is None:
            raise KimaValueError("load", f"inflation {p} Pa: need pure-rolling points at >= 2 loads "
                                         "for the vertical law")
        gt, gs = fit_power_law(d, ls), fit_power_law(z, ls)
        for kind, g in (("vertical_total", gt), ("vertical_soil", gs)):
            report.append(dict(source=source, inflation_Pa=p, load_N=math.nan, quantity="Fz", kind=kind,
                               model="F = a d^n (global, for reference)", r2=g.r2, rmse=g.rmse,
                               max_abs=g.max_abs, n=int(ls.size), a=g.a, n_exp=g.n))
        vert[p] = (ls, d, z, nd, nz)
    done = {}
    prev = {}  # last fit per (inflation, quantity): a start for the next load (smooth coefficients)
    for p, l in it:
        sel = (P == p) & (L == l)
        if data.sinkage is None:
            law = nan_law
        else:
            ls, d, z, nd, nz = vert[p]
            if l not in ls:
                raise KimaValueError("data", f"inflation {p} Pa, load {l} N: no pure-rolling point")
            k = int(np.flatnonzero(ls == l)[0])
            law = dict(a_total=l / d[k] ** nd[k], n_total=float(nd[k]), a_soil=l / z[k] ** nz[k],
                       n_soil=float(nz[k]))
        # identical data at another pressure (KIMA has no inflation dependence): reuse the fits
        h = hash(tuple(np.concatenate([data.load[sel], data.slip[sel], data.slip_angle[sel]]
                                      + [v[sel] for v in (data.Fx, data.Fy, data.Mz, data.sinkage)
                                         if v is not None] + [data.deflection[sel]]).tolist()))
        if h in done:
            for rec in done[h][0]:
                records.append(dict(rec, inflation_Pa=p, **law))
            for rr in done[h][1]:
                report.append(dict(rr, inflation_Pa=p))
            continue
        n_rec, n_rep = len(records), len(report)
        fits = {}
        if data.Fx is not None:
            ax_ = sel & pure_x
            if np.sum(ax_) < 4:
                raise KimaValueError("data", f"inflation {p} Pa, load {l} N: need >= 4 pure-slip points "
                                             "(slip angle 0) for fx")
            x_s = data.slip[ax_]
            fits["fx"] = (fit_mf(x_s, data.Fx[ax_] / l, options.fx_model, options.n_starts, options.seed,
                                 C_max=options.C_max, E_max=options.E_max, starts=prev.get((p, "fx"), ())),
                          x_s)
        ay = sel & pure_y
        if np.sum(ay) < 4 and (data.Fy is not None or data.Mz is not None):
            raise KimaValueError("data", f"inflation {p} Pa, load {l} N: need >= 4 pure-cornering points "
                                         f"(slip 0) for {'fy' if data.Fy is not None else 'mz'}")
        if data.Fy is not None:
            fits["fy"] = (fit_mf(data.slip_angle[ay], data.Fy[ay] / l, options.fy_model, options.n_starts,
                                 options.seed, C_max=options.C_max, E_max=options.E_max,
                                 starts=prev.get((p, "fy"), ())), data.slip_angle[ay])
        if data.Mz is not None and np.any(data.Mz[ay] != 0):
            fits["mz"] = (fit_mf(data.slip_angle[ay], data.Mz[ay] / l, options.mz_model, options.n_starts,
                                 options.seed, C_max=options.C_max, E_max=options.E_max,
                                 starts=prev.get((p, "mz"), ())), data.slip_angle[ay])
        cs = sel & comb
        for q, (f, xs) in fits.items():
            prev[(p, q)] = (f.coef,)
            rec = dict(quantity=q, source=source, inflation_Pa=p, load_N=l, **f.coef, **law,
                       x_min=f.x_min, x_max=f.x_max, R2=f.r2, rmse=f.rmse, max_abs=f.max_abs,
                       note=f"fit {f.model}")
            report.append(dict(source=source, inflation_Pa=p, load_N=l, quantity=q, kind="pure",
                               model=f.model, r2=f.r2, rmse=f.rmse, max_abs=f.max_abs, n=int(xs.size),
                               coef={k: f.coef.get(k, f.coef["B"] * f.coef["C"] * f.coef["D"]) for k in f.ci95},
                               ci95=f.ci95, cond=f.cond,
                               at_bound=list(f.at_bound)))
            if options.combined and np.sum(cs) >= 8:
                y = {"fx": data.Fx, "fy": data.Fy, "mz": data.Mz}[q][cs] / l
                own = data.slip[cs] if q == "fx" else data.slip_angle[cs]
                wf = fit_weighting(q, data.slip[cs], data.slip_angle[cs], y, f(own),
                                   n_starts=options.n_starts, seed=options.seed)
                rec.update(wf.w)
                report.append(dict(source=source, inflation_Pa=p, load_N=l, quantity=q, kind="weighting",
                                   model="MF 5.2-style G", r2=wf.r2, rmse=wf.rmse, max_abs=wf.max_abs, n=wf.n))
            records.append(rec)
        done[h] = (records[n_rec:], report[n_rep:])
    partial = data.Fx is None or data.Fy is None or data.sinkage is None
    return MFTable.from_records(records, source=source, partial=partial), report


def kima_sweep_data(tire, soil, loads, inflations=(700e3,), mode="deformable", speed=1.0, n_slip=41,
                    n_angle=21, angle_max_deg=20.0, combined_slips=None, combined_angles_deg=None,
                    config=None):
    """Steady KIMA sweeps for :func:`fit_table`.

    Per inflation and load: pure slip on ``n_slip`` slips in [-1, 1] plus
    +-0.005, 0.01, 0.02 (slip angle 0), pure cornering on ``n_angle`` angles
    in [0, angle_max_deg] plus 0.1, 0.25, 0.5, 0.75 deg, a combined grid
    (default slips -1..1 step 0.1 without 0 and +-0.02, times angles 0.5, 1,
    2, 4, 6, 8, 10, 12, 15, 20 deg), and pure rolling at loads 0.97 L and 1.03 L
    (local exponents of the vertical law).  KIMA sees the inflation pressure
    through the tire's parameters: each pressure and load uses
    ``tire.at_pressure(p, load)`` (K_t, D_t of the tire preset's pressure law,
    seed Table 5.10; 500 and 700 kPa).

    Parameters
    ----------
    tire, soil : Tire, Soil
        Model parameters (SI).
    loads : sequence of float
        Node loads [N].
    inflations : sequence of float
        Inflation pressures [Pa].
    mode : str
        KIMA mode (``deformable``, ``rigid``, ``auto``).
    speed : float
        Travel speed [m/s].

    Returns
    -------
    SweepData
    """
    from ..kima import sweep

    # dense near zero: KIMA's curves are steep there, and a fit without points
    # there may do anything between 0 and the first point
    s_pure = np.union1d(np.linspace(-1.0, 1.0, n_slip), [-0.02, -0.01, -0.005, 0.005, 0.01, 0.02])
    a_pure = np.radians(np.union1d(np.linspace(0.0, angle_max_deg, n_angle), [0.1, 0.25, 0.5, 0.75]))
    cs = np.array([v for v in np.round(np.linspace(-1, 1, 21), 10) if v != 0.0] + [-0.02, 0.02]) \
        if combined_slips is None else np.asarray(combined_slips, float)
    ca = np.radians(combined_angles_deg if combined_angles_deg is not None
                    else [0.5, 1, 2, 4, 6, 8, 10, 12, 15, 20])
    S, A = np.meshgrid(cs, ca, indexing="ij")
    parts = []
    for p in inflations:
        for L in loads:
            t = tire.at_pressure(float(p), L)  # the tire preset's pressure law (K_t, D_t)
            ll = np.concatenate([np.full(s_pure.size, L), np.full(a_pure.size, L), np.full(S.size, L),
                                 [0.97 * L, 1.03 * L]])
            ss = np.concatenate([s_pure, np.zeros(a_pure.size), S.ravel(), [0.0, 0.0]])
            aa = np.concatenate([np.zeros(s_pure.size), a_pure, A.ravel(), [0.0, 0.0]])
            r = sweep(t, soil, ll, ss, aa, speed=speed, mode=mode, config=config)
            parts.append((ll, ss, aa, np.full(ll.size, float(p)), r))
    cat = lambda f: np.concatenate([f(x) for x in parts])  # noqa: E731
    return SweepData(load=cat(lambda x: x[0]), slip=cat(lambda x: x[1]), slip_angle=cat(lambda x: x[2]),
                     inflation=cat(lambda x: x[3]), Fx=cat(lambda x: x[4].Fx), Fy=cat(lambda x: x[4].Fy),
                     Mz=cat(lambda x: x[4].Mz), sinkage=cat(lambda x: x[4].sinkage),
                     deflection=cat(lambda x: x[4].deflection))


def compare_kima(table, tire, soil, loads, inflation, mode="deformable", speed=1.0, n=41,
                 angle_max_deg=20.0):
    """Errors of a table against KIMA steady states, in % of the load.

    Pure slip: Fx on ``n`` slips in [-1, 1] (alpha = 0) and Fy on ``n`` angles
    in [0, angle_max_deg] (slip 0); combined: Fx and Fy on slips -1..1 x
    angles 0..angle_max_deg (21 x 11).  Mz errors are in % of load x r.

    Returns
    -------
    dict
        ``pure_Fx``, ``pure_Fy``, ``pure_Mz``, ``combined_Fx``, ``combined_Fy``,
        ``combined_Mz``: largest |error| [%]; ``sinkage_mm``: largest sinkage error.
    """
    from ..kima import sweep
    from .evaluate import evaluate

    t = tire.at_pressure(float(inflation))  # pressure law at its reference load
    loads = np.asarray(loads, float)[:, None]
    s = np.linspace(-1, 1, n)[None, :]
    a = np.radians(np.linspace(0, angle_max_deg, n))[None, :]
    out = {}
    for name, ss, aa in (("pure_x", s, 0.0 * s), ("pure_y", 0.0 * a, a)):
        k = sweep(t, soil, loads + 0 * ss, ss + 0 * loads, aa + 0 * loads, speed=speed, mode=mode)
        m = evaluate(table, loads + 0 * ss, ss + 0 * loads, aa + 0 * loads, inflation)
        if name == "pure_x":
            out["pure_Fx"] = float(np.max(np.abs(m.Fx - k.Fx) / loads) * 100)
            out["sinkage_mm"] = float(np.max(np.abs(m.sinkage - k.sinkage)[:, n // 2]) * 1e3)
        else:
            out["pure_Fy"] = float(np.max(np.abs(m.Fy - k.Fy) / loads) * 100)
            out["pure_Mz"] = float(np.max(np.abs(m.Mz - k.Mz) / (loads * tire.r)) * 100)
    S, A = np.meshgrid(np.linspace(-1, 1, 21), np.radians(np.linspace(0, angle_max_deg, 11)), indexing="ij")
    LL = loads[:, :, None] + 0 * S[None]
    SS, AA = S[None] + 0 * LL, A[None] + 0 * LL
    k = sweep(t, soil, LL, SS, AA, speed=speed, mode=mode)
    m = evaluate(table, LL, SS, AA, inflation)
    out["combined_Fx"] = float(np.max(np.abs(m.Fx - k.Fx) / LL) * 100)
    out["combined_Fy"] = float(np.max(np.abs(m.Fy - k.Fy) / LL) * 100)
    out["combined_Mz"] = float(np.max(np.abs(m.Mz - k.Mz) / (LL * tire.r)) * 100)
    return out


def _save(fig, path):
    """Lay out, write (PNG, 90 dpi) and close a figure; return its path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _pure_curve(table, q, p, l, x):
    """Pure-slip curve of quantity ``q`` [N or N m] at node (``p``, ``l``) over ``x`` (slip or rad)."""
    if not table.missing:
        from .evaluate import evaluate

        r = evaluate(table, l, x if q == "fx" else 0.0, 0.0 if q == "fx" else x, p)
        return {"fx": r.Fx, "fy": r.Fy, "mz": r.Mz}[q]
    from .fitting import mf_curve

    rec = next(r for r in table.active_records() if r["quantity"] == q and _key(r["inflation_Pa"]) == _key(p)
               and _key(r["load_N"]) == _key(l))
    return mf_curve(x, *(rec[c] for c in ("D", "C", "B", "E", "Ea", "Sh", "Sv", "A", "nb"))) * l


def plot_fits(table, data, out_prefix):
    """PNG plots of data vs the table: ``<prefix>_fx.png``, ``_fy.png``, ``_mz.png``, ``_combined.png``, ``_vertical.png``.

    Parameters
    ----------
    table : MFTable
        The fitted table (active source).
    data : SweepData
        The data it was fitted to.
    out_prefix : str or Path
        Path prefix of the PNG files.

    Returns
    -------
    list of Path
        Files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .evaluate import MFContact, evaluate

    out_prefix = Path(out_prefix)
    out_prefix.parent.mkdir(parents=True, exist_ok=True)
    P = np.array([_key(v) for v in data.inflation])
    L = np.array([_key(v) for v in data.load])
    pure_x = np.abs(data.slip_angle) < 1e-12
    pure_y = np.abs(data.slip) < 1e-12
    files = []
    ps = table.inflations
    for q, mask, xname in (("fx", pure_x, "slip"), ("fy", pure_y, "slip_angle"), ("mz", pure_y, "slip_angle")):
        if q not in data.channels or not any(r["quantity"] == q for r in table.active_records()):
            continue
        fig, axes = plt.subplots(1, len(ps), figsize=(6 * len(ps), 4.5), squeeze=False)
        for ax, p in zip(axes[0], ps):
            for l in table.loads(p):
                sel = mask & (P == _key(p)) & (L == _key(l))
                if not sel.any():
                    continue
                x = getattr(data, xname)[sel]
                o = np.argsort(x)
                y = {"fx": data.Fx, "fy": data.Fy, "mz": data.Mz}[q][sel][o] / 1e3
                xf = np.linspace(x.min(), x.max(), 200)
                yf = _pure_curve(table, q, p, l, xf) / 1e3
                xs = x[o] if q == "fx" else np.degrees(x[o])
                xfs = xf if q == "fx" else np.degrees(xf)
                line, = ax.plot(xfs, yf, "-", label=f"{l / 1e3:g} kN fit")
                ax.plot(xs, y, "o", ms=3, color=line.get_color())
            ax.set_xlabel("slip [-]" if q == "fx" else "slip angle [deg]")
            ax.set_ylabel({"fx": "Fx [kN]", "fy": "Fy [kN]", "mz": "Mz [kN m]"}[q])
            ax.set_title(f"{table.source}: {q} at {p / 1e3:g} kPa (dots: data, lines: table)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        files.append(_save(fig, f"{out_prefix}_{q}.png"))
    comb = ~pure_x & ~pure_y
    if comb.any() and not table.missing:
        p = ps[-1]
        loads = table.loads(p)
        l = loads[len(loads) // 2]
        sel = comb & (P == _key(p)) & (L == _key(l))
        if sel.any():
            fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
            for a in sorted(set(np.round(data.slip_angle[sel], 12)))[::2]:
                m = sel & (np.abs(data.slip_angle - a) < 1e-9)
                o = np.argsort(data.slip[m])
                sf = np.linspace(-1, 1, 200)
                r = evaluate(table, l, sf, a, p)
                for ax, F, Ff in ((axes[0], data.Fx, r.Fx), (axes[1], data.Fy, r.Fy)):
                    line, = ax.plot(sf, Ff / 1e3, "-", label=f"{np.degrees(a):.0f} deg")
                    ax.plot(data.slip[m][o], F[m][o] / 1e3, "o", ms=3, color=line.get_color())
            from matplotlib.lines import Line2D

            # which is which: the markers are the data the table was fitted to (KIMA sweeps for
            # --source kima), the lines the MF table
            src = {"kima": "KIMA", "fe": "FE"}.get(table.source, table.source)
            key = [Line2D([], [], color="0.3", ls="-", label="lines: MF table"),
                   Line2D([], [], color="0.3", ls="none", marker="o", ms=3, label=f"dots: {src} data")]
            for ax, nm in zip(axes, ("Fx [kN]", "Fy [kN]")):
                ax.set_xlabel("slip [-]")
                ax.set_ylabel(nm)
                ax.grid(True, alpha=0.3)
                h, lab = ax.get_legend_handles_labels()
                ax.legend(key + h, [k.get_label() for k in key] + [f"slip angle {x}" for x in lab], fontsize=7)
                ax.set_title(f"combined slip, {l / 1e3:g} kN, {p / 1e3:g} kPa: {src} data vs MF table")
            files.append(_save(fig, f"{out_prefix}_combined.png"))
    if table.missing:      # a partial table has no vertical law (or no fx / fy) to evaluate
        return files
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for p in ps:
        roll = pure_x & pure_y & (P == _key(p))
        c = MFContact(table, p)
        d = data.sinkage + data.deflection
        if roll.any():
            dd = np.linspace(0.0, d[roll].max() * 1.2, 200)[1:]
            line, = ax.plot(dd * 1e3, [c.force(v) / 1e3 for v in dd], "-", label=f"{p / 1e3:g} kPa: total d")
            ax.plot(d[roll] * 1e3, data.load[roll] / 1e3, "o", ms=3, color=line.get_color())
            line, = ax.plot(dd * 1e3, np.nan * dd, "--")
            z = data.sinkage[roll]
            ls = np.linspace(data.load[roll].min() * 0.5, data.load[roll].max() * 1.2, 100)
            zz = evaluate(table, ls, 0.0, 0.0, p).sinkage
            ax.plot(zz * 1e3, ls / 1e3, "--", color=line.get_color(), label=f"{p / 1e3:g} kPa: soil sinkage")
            ax.plot(z * 1e3, data.load[roll] / 1e3, "s", ms=3, color=line.get_color())
    ax.set_xlabel("penetration [mm]")
    ax.set_ylabel("Fz [kN]")
    ax.set_title(f"{table.source}: vertical laws (markers: data)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    files.append(_save(fig, f"{out_prefix}_vertical.png"))
    return files
