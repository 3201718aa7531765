"""PNG plots of co-simulation results (time histories and seed-style curves)."""

import math
from pathlib import Path

import numpy as np

from ..seed_data import mf_fits

__all__ = ["plot_scenario", "plot_time_histories", "seed_mf_curves"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    """Lay out, write (PNG, 110 dpi) and close ``fig``; return the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_time_histories(results, wheel, channels, path, title="", units=None, scale=None):
    """One subplot per channel of ``wheel``, one line per variant; returns the PNG path.

    Parameters
    ----------
    results : dict
        variant -> (variant tables, Result).
    wheel : str
        Wheel name (channel prefix) or "" for plain channel names.
    channels : sequence of str
    path : Path
    units, scale : dict, optional
        Axis label and factor per channel.
    """
    plt = _plt()
    units, scale = units or {}, scale or {}
    n = len(channels)
    ncol = 2 if n > 3 else 1
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 2.3 * nrow), sharex=True, squeeze=False)
    for ax, ch in zip(axes.flat, channels):
        for name, (_, res) in results.items():
            key = f"{wheel}.{ch}" if wheel else ch
            ax.plot(res.t, res[key] * scale.get(ch, 1.0), lw=1.0, label=name)
        ax.set_ylabel(units.get(ch, ch))
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if len(results) > 1:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


_UNITS = {"sinkage": "sinkage [mm]", "deflection": "deflection [mm]", "rut_depth": "rut depth [mm]",
          "Fz": "Fz [kN]", "Fx": "Fx [kN]", "Fy": "Fy [kN]", "My": "My [kN m]", "Mz": "Mz [kN m]",
          "slip": "slip [-]", "slip_angle": "slip angle [deg]", "omega": "omega [rad/s]"}
_SCALE = {"sinkage": 1e3, "deflection": 1e3, "rut_depth": 1e3, "Fz": 1e-3, "Fx": 1e-3, "Fy": 1e-3,
          "My": 1e-3, "Mz": 1e-3, "slip_angle": 180 / math.pi}


def plot_scenario(scn, results, summary, out):
    """Write the plots of a scenario run into ``out``; return the list of PNG paths."""
    out = Path(out)
    paths = []
    if scn.rig in ("single_wheel_tester", "drop_drive"):
        chans = ["sinkage", "Fz", "Fx", "My", "slip", "rut_depth"]
        if scn.rig == "drop_drive":
            chans = ["sinkage", "Fz", "Fx", "Fy", "My", "Mz"]
        paths.append(plot_time_histories(results, "wheel", chans, out / "time_histories.png",
                                         f"{scn.name}: time histories", _UNITS, _SCALE))
    if scn.rig == "single_wheel_tester":
        paths.append(_plot_rolling(scn, results, summary, out / "rolling_test.png"))
    elif scn.rig == "drop_drive":
        paths.append(_plot_drop_detail(scn, results, out / "sinkage_phase1.png"))
    elif scn.rig == "sweep":
        paths.extend(_plot_sweep(scn, summary, out / "sweep_curves.png"))
        some = {k: v for k, v in list(results.items())[:1]}
        _, res = next(iter(some.values()))
        wheels = [w for w in _wheels(res)][:: max(1, len(_wheels(res)) // 5)]
        plt = _plt()
        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        for w in wheels:
            for ax, ch in zip(axes, ("Fx", "Fy", "Fz")):
                ax.plot(res.t, res[f"{w}.{ch}"] * 1e-3, lw=0.9, label=w)
        for ax, ch in zip(axes, ("Fx", "Fy", "Fz")):
            ax.set_ylabel(f"{ch} [kN]")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=6, ncol=3)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"{scn.name}: time histories of some sweep points", fontsize=10)
        p = _save(fig, out / "time_histories.png")
        paths.append(p)
    elif scn.rig == "excavator":
        paths.append(_plot_excavator(scn, results, out / "excavator.png"))
    if scn.rig in ("single_wheel_tester", "drop_drive", "excavator"):
        paths.append(_plot_energy(scn, results, summary, out / "energy.png"))
    return paths


#: balance terms of the energy plot: (label, summary key, sign)
_BALANCE = (("applied work", "applied_work_J", 1.0), ("potential released (-dPE)", "potential_J", -1.0),
            ("kinetic (dKE)", "kinetic_J", 1.0))
#: the tire mechanisms (solver.contract.MECHANISMS) and their labels
_MECH_LABELS = {"compaction_J": "soil compaction (plastic)", "soil_elastic_J": "soil elastic (stored)",
                "soil_damping_J": "soil damping c_s", "reload_damping_J": "reload damping c_h",
                "shear_slip_J": "shear slip", "carcass_damping_J": "carcass damping D_t",
                "carcass_spring_J": "carcass spring K_t (stored)",
                "carcass_rolling_J": "carcass rolling (spin-moment levers)",
                "reload_loop_J": "reload loop (two-slope, rate-independent)"}


def _plot_energy(scn, results, summary, path):
    """The energy audit (docs/cosim.md): balance terms per variant, and the mechanisms over time."""
    plt = _plt()
    variants = [dict(v, name=k) for k, v in (summary.get("variants") or {}).items() if v.get("energy")]
    rows = [(label, key, sign) for label, key, sign in _BALANCE]
    rows += [(label, ("mechanisms_J", key), 1.0) for key, label in _MECH_LABELS.items()]
    rows += [("tires, unsplit (yaw, MF/linear tires)", "tires_unsplit_J", 1.0),
             ("input lag (coupling, -)", "input_lag_J", -1.0), ("residual", "residual_J", 1.0)]

    def value(e, key):
        if isinstance(key, tuple):
            m = e.get(key[0]) or {}
            return m.get(key[1], 0.0)
        return e.get(key) or 0.0

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13.0, 5.2), gridspec_kw={"width_ratios": [1.15, 1.0]})
    nv = max(1, len(variants))
    hgt = 0.8 / nv
    ypos = np.arange(len(rows))[::-1]
    for k, v in enumerate(variants):
        e = v["energy"]
        vals = [sign * value(e, key) * 1e-3 for _, key, sign in rows]
        ax.barh(ypos + (nv / 2 - k - 0.5) * hgt, vals, height=hgt, color=f"C{k}",
                label=f"{v.get('name', k)}: closure {100 * (e.get('closure_rel') or 0):+.2f} %, "
                      f"residual {100 * e['residual_rel']:+.2f} %")
    ax.axhline(ypos[2] - 0.5, color="0.5", lw=0.6)
    ax.axhline(ypos[-3] + 0.5, color="0.5", lw=0.6)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_yticks(ypos)
    ax.set_yticklabels([r[0] for r in rows], fontsize=8)
    ax.set_xlabel("energy [kJ]  (in: applied + potential released = out: the rest)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("energy audit per variant", fontsize=9)
    # the mechanisms over time (first variant, summed over the wheels)
    name, (_, res) = next(iter(results.items()))
    wheels = _wheels(res)
    for j, (key, label) in enumerate(_MECH_LABELS.items()):
        ch = "E_" + key[:-2]
        if not all(f"{w}.{ch}" in res.columns() for w in wheels):
            continue
        ax2.plot(res.t, sum(res[f"{w}.{ch}"] for w in wheels) * 1e-3, lw=1.0, color=f"C{j}", label=label)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("work since the start [kJ]")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    ax2.set_title(f"tire mechanisms over time ({name}, all wheels)", fontsize=9)
    fig.suptitle(f"{scn.name}: energy audit (docs/cosim.md)", fontsize=10)
    return _save(fig, path)


def _wheels(res):
    return sorted({c.split(".")[0] for c in res.columns() if c.endswith(".Fx")})


def _plot_rolling(scn, results, summary, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for name, (_, res) in results.items():
        axes[0].plot(res.t, -res["wheel.Fx"] * 1e-3, lw=1, label=f"model -Fx ({name})")
        axes[0].plot(res.t, res["wheel.Fz"] * 1e-3, lw=1, label=f"model Fz ({name})")
        axes[1].plot(res.t, res["wheel.sinkage"] * 1e3, lw=1, label="sinkage")
        axes[1].plot(res.t, res["wheel.rut_depth"] * 1e3, lw=1, label="rut depth")
    meas = summary.get("measured")
    if meas:
        # measured as a dashed line, the seed's FE value as open markers: the two lie within a few
        # per cent of each other (6.23 vs 6.38 kN at 34 kN, 500 kPa) and a second line would hide
        t_end = max(float(res.t[-1]) for _, res in results.values())
        tm = np.linspace(0.1, 0.95, 9) * t_end
        for ax, key, scale, unit, what in ((axes[0], "Fx", 1e-3, "kN", "resisting force"),
                                           (axes[1], "rut_depth", 1e3, "mm", "rut depth")):
            m, fe = meas[f"{key}_measured"] * scale, meas[f"{key}_fe"] * scale
            ax.axhline(m, color="k", ls="--", lw=1, label=f"measured {what} {m:.3g} {unit}")
            ax.plot(tm, np.full(tm.size, fe), ls="none", marker="D", ms=5, mfc="none", color="tab:red",
                    label=f"seed FE {what} {fe:.3g} {unit}")
    axes[0].set_ylabel("force [kN]")
    axes[1].set_ylabel("sinkage, rut depth [mm]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{scn.name}: vertical and longitudinal reacting force (cf. seed Fig. 6.34)", fontsize=10)
    return _save(fig, path)


def _plot_drop_detail(scn, results, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, (v, res) in results.items():
        w = res.window(0.0, v["mech"].t_drive)
        ax.plot(res.t[w], res["wheel.sinkage"][w] * 1e3, lw=1, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("soil sinkage [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{scn.name}: drop under constant load (cf. seed Fig. 4.7)", fontsize=10)
    return _save(fig, path)


def seed_mf_curves():
    """The seed's analytical MF fits (Tables 4.4, 4.5; eq. 4.23) as ``{(quantity, tire, load_N): f(x)}``.

    x is the slip [-] for ``fx`` and the slip angle [rad] for ``fy`` (the seed does not state the
    unit; rad is the reading of docs/design.md §7); Y is Fx/Fz or Fy/Fz [-].
    """
    from ..mf import mf_curve

    out = {}
    for r in mf_fits():
        if not r.source.startswith("analytical") or r.quantity not in ("fx", "fy"):
            continue

        def f(x, D=r.D, C=r.C, B=r.B, E=r.E, Sh=r.Sh, Sv=r.Sv):
            return mf_curve(x, D, C, B, E, Sh=Sh, Sv=Sv)   # eq. (4.23)

        out[(r.quantity, r.tire, r.load_N)] = f
    return out


def _sweep_groups(summary):
    """Each (variant, load) group of a sweep summary with its kind: ``"combined"`` (curves against
    slip at several slip angles), ``"angle"`` (a slip-angle sweep) or ``"slip"`` (a slip sweep)."""
    out = []
    for vname, s in summary["variants"].items():
        pts = s["points"]
        for load in sorted({p["load"] for p in pts}):
            P = [p for p in pts if p["load"] == load]
            slip = np.array([p["slip"] for p in P])
            alpha = np.degrees([p["slip_angle"] for p in P])
            nominal = np.round(np.degrees(np.arctan2([p["vy"] for p in P], np.abs([p["vx"] for p in P]))), 1)
            groups = sorted(set(nominal.tolist()))
            if len(groups) > 1 and all(np.sum(nominal == g) > 1 for g in groups):
                kind = "combined"
            elif np.ptp(alpha) > np.ptp(slip) * 57.3 * 0.1 and np.ptp(alpha) > 0.5:
                kind = "angle"
            else:
                kind = "slip"
            out.append((kind, vname, s["mode"], load, P))
    return out


def _plot_sweep(scn, summary, path):
    """``path`` for the sweep's first kind of curves; a scenario that mixes kinds (e.g. a slip and
    a slip-angle variant) gets one more figure per further kind, ``<stem>_<kind>.png``, so no
    panel mixes abscissas or quantities."""
    groups = _sweep_groups(summary)
    kinds = list(dict.fromkeys(k for k, *_ in groups))
    path = Path(path)
    paths = []
    for n, kind in enumerate(kinds):
        p = path if n == 0 else path.with_name(f"{path.stem}_{kind}{path.suffix}")
        paths.append(_plot_sweep_kind(scn, [g for g in groups if g[0] == kind], kind, p))
    return paths


def _plot_sweep_kind(scn, groups, kind, path):
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    seed = seed_mf_curves()
    for _, vname, mode, load, P in groups:
        lab = f"{vname} {load / 1e3:.0f} kN"
        fz = np.array([p["Fz"] for p in P])
        slip = np.array([p["slip"] for p in P])
        alpha = np.degrees([p["slip_angle"] for p in P])
        fx, fy, mz, my, rc = (np.array([p[k] for p in P]) for k in ("Fx", "Fy", "Mz", "My", "Rc"))
        sink = np.array([p["sinkage"] for p in P])
        sfx, sfy = seed.get(("fx", mode, load)), seed.get(("fy", mode, load))
        nominal = np.round(np.degrees(np.arctan2([p["vy"] for p in P], np.abs([p["vx"] for p in P]))), 1)
        groups_a = sorted(set(nominal.tolist()))
        if kind == "combined":   # seed Figs. 4.19-4.21: curves vs slip at constant slip angles
            for g in groups_a:
                m = nominal == g
                o = np.argsort(slip[m])
                lg = f"{lab}, alpha {g:g} deg"
                axes[0, 0].plot(slip[m][o], (fx / fz)[m][o], "o-", ms=3, label=lg)
                axes[0, 1].plot(slip[m][o], (fy / fz)[m][o], "o-", ms=3, label=lg)
                axes[1, 0].plot(slip[m][o], sink[m][o] * 1e3, "o-", ms=3, label=lg)
                axes[1, 1].plot(slip[m][o], (mz / fz)[m][o], "o-", ms=3, label=lg)
            for ax in axes.flat:
                ax.set_xlabel("slip [-]")
            axes[1, 1].set_ylabel("Mz / Fz [m]")
        elif kind == "angle":
            o = np.argsort(alpha)
            line = axes[0, 1].plot(alpha[o], (fy / fz)[o], "o-", ms=3, label=lab)[0]
            if sfy is not None:
                xa = np.linspace(0.0, alpha.max(), 60)
                axes[0, 1].plot(xa, sfy(np.radians(xa)), "--", color=line.get_color(), lw=1,
                                label=f"seed Table 4.5 {lab}")
            axes[1, 1].plot(alpha[o], (mz / fz)[o], "o-", ms=3, label=lab)
            axes[1, 1].set_ylabel("Mz / Fz [m]")
            axes[0, 0].plot(alpha[o], (fx / fz)[o], "o-", ms=3, label=lab)
            axes[1, 0].plot(alpha[o], sink[o] * 1e3, "o-", ms=3, label=lab)
            for ax in axes.flat:
                ax.set_xlabel("slip angle [deg]")
        else:
            o = np.argsort(slip)
            line = axes[0, 0].plot(slip[o], (fx / fz)[o], "o-", ms=3, label=lab)[0]
            if sfx is not None and np.ptp(alpha) < 1e-9:
                xs = np.linspace(slip.min(), slip.max(), 80)
                axes[0, 0].plot(xs, sfx(xs), "--", color=line.get_color(), lw=1, label=f"seed Table 4.4 {lab}")
            axes[1, 0].plot(slip[o], sink[o] * 1e3, "o-", ms=3, label=lab)
            if np.ptp(alpha) > 1e-9:
                axes[0, 1].plot(slip[o], (fy / fz)[o], "o-", ms=3, label=lab)
                axes[1, 1].plot(slip[o], (mz / fz)[o], "o-", ms=3, label=lab)
                axes[1, 1].set_ylabel("Mz / Fz [m]")
            else:
                axes[0, 1].plot(slip[o], (rc / fz)[o], "o-", ms=3, label=lab)
                axes[0, 1].set_ylabel("Rc / Fz (compaction resistance) [-]")
                axes[1, 1].plot(slip[o], (my / fz)[o], "o-", ms=3, label=lab)
                axes[1, 1].set_ylabel("My / Fz [m]")
            for ax in axes.flat:
                ax.set_xlabel("slip [-]")
    axes[0, 0].set_ylabel("Fx / Fz [-]")
    if not axes[0, 1].get_ylabel():
        axes[0, 1].set_ylabel("Fy / Fz [-]")
    axes[1, 0].set_ylabel("sinkage [mm]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6)
    axes[0, 1].legend(fontsize=6)
    what = {"slip": "slip sweep", "angle": "slip-angle sweep", "combined": "combined slip"}[kind]
    fig.suptitle(f"{scn.name}: steady values, {what} (cf. seed Figs. 4.11-4.16, 5.36, 5.43)", fontsize=10)
    return _save(fig, path)


def _legend_strip(ax, handles, top=True, ncol=None, also=()):
    """Legend in a strip freed above (or below) the data of ``ax`` (and of the twin axes ``also``).

    The y range grows by the strip's height, so the legend never covers a curve.
    """
    ncol = ncol or len(handles)
    rows = -(-len(handles) // ncol)
    frac = 0.1 * rows + 0.04
    for a in (ax, *also):
        lo, hi = a.get_ylim()
        span = (hi - lo) / (1.0 - frac)
        a.set_ylim((lo, lo + span) if top else (hi - span, hi))
    ax.legend(handles=handles, fontsize=7, ncol=ncol, loc="upper center" if top else "lower center",
              framealpha=0.9, handlelength=1.6, columnspacing=1.0)


def _plot_excavator(scn, results, path):
    """Excavator runs; with several variants one line style per variant and one colour per wheel."""
    from matplotlib.lines import Line2D

    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(11, 9))
    styles = ("-", "--", ":", "-.")
    colours = {"FL": "C0", "FR": "C1", "RL": "C2", "RR": "C3"}
    many = len(results) > 1
    ax2 = axes[2, 0].twinx()
    for k, (name, (_, res)) in enumerate(results.items()):
        ls = styles[k % len(styles)]
        axes[0, 0].plot(res["X"], res["Y"], ls, color="k", lw=1)
        axes[0, 1].plot(res.t, res["dof.ux"], ls, color="C0", lw=1)
        axes[0, 1].plot(res.t, res["dof.yaw_rate"], ls, color="C1", lw=1)
        for w, c in colours.items():
            axes[1, 0].plot(res.t, res[f"{w}.Fz"] * 1e-3, ls, color=c, lw=1)
            axes[1, 1].plot(res.t, res[f"{w}.slip"], ls, color=c, lw=1)
            axes[2, 1].plot(res.t, res[f"{w}.sinkage"] * 1e3, ls, color=c, lw=1)
        axes[2, 0].plot(res.t, np.degrees(res["pitch"]), ls, color="C0", lw=1)
        axes[2, 0].plot(res.t, np.degrees(res["roll"]), ls, color="C1", lw=1)
        ax2.plot(res.t, res["drive_torque"] * 1e-3, ls, color="k", lw=0.6, alpha=0.6)
    # one legend entry per colour, and per line style when there are several variants
    variants = [Line2D([], [], color="0.35", ls=styles[k % len(styles)], lw=1, label=name)
                for k, name in enumerate(results)] if many else []
    line = lambda c, label, **kw: Line2D([], [], color=c, lw=1, label=label, **kw)  # noqa: E731
    wheels = [line(c, w) for w, c in colours.items()] + variants
    axes[0, 0].set_xlabel("X [m]")
    axes[0, 0].set_ylabel("Y [m]")
    axes[0, 0].axis("equal")
    axes[0, 1].set_ylabel("u_x [m/s], yaw rate [rad/s]")
    axes[1, 0].set_ylabel("Fz [kN]")
    axes[1, 1].set_ylabel("slip [-]")
    axes[2, 0].set_ylabel("angle [deg]")
    axes[2, 1].set_ylabel("sinkage [mm]")
    # the torque's right axis is named in the legend: an axis label would run into the next panel's
    ax2.tick_params(axis="y", labelsize=8)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    if many:
        axes[0, 0].legend(handles=variants, fontsize=7)
    _legend_strip(axes[0, 1], [line("C0", "u_x"), line("C1", "yaw rate")] + variants, top=False)
    for ax in (axes[1, 0], axes[1, 1], axes[2, 1]):
        _legend_strip(ax, wheels, ncol=min(len(wheels), 6))
    _legend_strip(axes[2, 0], [line("C0", "pitch (nose down +)"), line("C1", "roll (left up +)"),
                               line("k", "torque/wheel [kN m], right axis", alpha=0.6)] + variants,
                  top=False, ncol=2, also=(ax2,))
    for ax in axes[1:].flat:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{scn.name}: {scn.description or 'excavator on soft soil'}", fontsize=10)
    return _save(fig, path)
