"""Plate-sinkage benchmark and studies of the FE module (docs/fe_contact.md).

Run from the repository root:

* ``python bench/bench_fe_plate.py`` -- :func:`bench_plate`: the default plate-sinkage run,
  the seed's plate (280 mm x 100 mm, ch. 7) pushed 20 mm into the chapter-5 soil block
  (1 m x 1 m x 0.5 m, quarter model, 10 mm under the plate) at 0.1 m/s (the default speed;
  the pressure is rate-insensitive there, docs/fe.md); prints the wall and CPU time against
  the issue's 5-minute target, the load average and the element-steps per second.
* ``python bench/bench_fe_plate.py --study`` -- the verification studies:
  three-mesh convergence of the plane-strain strip plate (h = 20, 10, 5 mm; ``--hs``) with the
  observed order (Richardson), the slab against a 3-D strip of the same width, and the
  energy balance of every run (target 2 %).
* ``python bench/bench_fe_plate.py --study3d`` -- :func:`study3d`: three-mesh convergence of
  the 3-D quarter model (seed plate and block, 20 mm at 0.05 m/s; h = 50, 25, 12.5 mm under
  the plate by splitting every element of the coarse mesh) with the observed order and the
  Richardson limit of the force at 20 mm and the pressure at two sinkages.
* ``python bench/bench_fe_plate.py --edge-study [--hs H1 H2 H3]`` -- :func:`edge_study`: the
  plate edge on a node row against midway between two node rows, a three-mesh family of the
  3-D quarter model each (test-field soil, 20 mm at 0.2 m/s), observed orders and Richardson
  limits, ``plate_edge_study.png``.
* ``--out DIR`` writes each run's history CSV, VTU fields and PNGs under DIR (default
  ``bench_out/fe_plate``); ``--quick`` shrinks every case (smoke test of the script).
"""

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from solver.fe.plate import plate_sinkage  # noqa: E402

TARGET_WALL_S = 300.0


def _say(msg):
    print(msg, file=sys.stderr, flush=True)


def bench_plate(out, quick=False):
    """The default 20 mm plate-sinkage run; returns a dict of measured numbers."""
    kw = dict(width=0.1, length=0.28, sinkage=0.02, speed=0.1, h_fine=0.01, h_coarse=0.05)
    if quick:
        kw.update(sinkage=0.004, h_fine=0.02, block=(0.6, 0.6, 0.3))
    _say("bench_plate: default plate-sinkage run (3d quarter model, chapter-5 soil)")
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    r = plate_sinkage(out=Path(out) / "default", name="plate_default", **kw)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    load1 = os.getloadavg()[0]
    res = dict(case="default_3d", n_elements=r.n_elements, n_steps=r.fe.n_steps, wall_s=wall, cpu_s=cpu,
               load_average=(load0, load1), cpu_us_per_element_step=1e6 * cpu / (r.n_elements * r.fe.n_steps),
               loop_wall_s=r.fe.wall_s, element_steps_per_s=r.fe.element_steps_per_s,
               pressure_at_end_kPa=float(r.pressure_Pa[-1] / 1e3), sinkage_at_end_mm=float(1e3 * r.sinkage_m[-1]),
               travel_at_end_mm=float(1e3 * r.travel_m[-1]), balance_error=r.balance["error"],
               energies={k: float(v) for k, v in r.energies.items()})
    print(f"default plate run: {r.n_elements} elements, {r.fe.n_steps} steps, wall {wall:.1f} s "
          f"(target <= {TARGET_WALL_S:.0f} s: {'met' if wall <= TARGET_WALL_S else 'NOT met'}), CPU {cpu:.1f} s "
          f"({res['cpu_us_per_element_step']:.3f} us per element-step), load average {load0:.1f} -> {load1:.1f}, "
          f"{r.fe.element_steps_per_s:.3g} element-steps/s wall; p = {res['pressure_at_end_kPa']:.1f} kPa at "
          f"{res['sinkage_at_end_mm']:.2f} mm soil sinkage; energy balance error {100 * r.balance['error']:.3f} %")
    return res


def study(out, quick=False, hs=None, edge_rim=None, edge=None):
    """Slab convergence (3 meshes, ratio 2), slab vs 3-D strip, energy balances; returns a dict."""
    if hs is None:
        hs = (0.04, 0.02, 0.01) if quick else (0.02, 0.01, 0.005)
    hs = tuple(float(h) for h in hs)
    sink = 0.006 if quick else 0.02
    base = dict(width=0.1, sinkage=sink, speed=0.1, h_coarse=0.05, edge_rim=edge_rim, edge=edge)
    runs = {}
    for h in hs:
        _say(f"study: plane-strain strip plate, h = {1e3 * h:g} mm")
        t0 = time.perf_counter()
        r = plate_sinkage(kind="slab", h_fine=h, out=Path(out) / f"slab_h{1e3 * h:g}mm", name=f"slab_h{1e3 * h:g}mm",
                          **base)
        runs[h] = (r, time.perf_counter() - t0)
    probes = (0.5 * sink, sink * 0.98)
    conv = []
    for s in probes:
        p = [float(runs[h][0].pressure_at(s)) for h in hs]
        d1, d2 = p[0] - p[1], p[1] - p[2]
        order = math.log(abs(d1 / d2)) / math.log(hs[0] / hs[1]) if d2 != 0 and d1 * d2 > 0 else float("nan")
        p_ext = p[2] - d2 / ((hs[0] / hs[1]) ** order - 1) if math.isfinite(order) else float("nan")
        conv.append(dict(sinkage_mm=1e3 * s, pressure_kPa=[x / 1e3 for x in p], observed_order=order,
                         richardson_kPa=p_ext / 1e3, fine_vs_extrapolated=(p[2] - p_ext) / p_ext))
        print(f"convergence at {1e3 * s:.1f} mm: p = " + ", ".join(f"{x / 1e3:.2f}" for x in p)
              + f" kPa (h = {', '.join(f'{1e3 * h:g}' for h in hs)} mm), observed order {order:.2f}, "
              f"Richardson {p_ext / 1e3:.2f} kPa")
    hm = hs[1]
    _say(f"study: 3-D strip (4 element layers between roller planes), h = {1e3 * hm:g} mm")
    strip = plate_sinkage(kind="strip", h_fine=hm, strip_layers=4, out=Path(out) / "strip", name="strip", **base)
    slab = runs[hm][0]
    ss = np.linspace(0.2 * sink, 0.98 * sink, 5)
    dev = [float(strip.pressure_at(s) / slab.pressure_at(s) - 1.0) for s in ss]
    print("slab vs 3-D strip (same width, same mesh in x-z): relative pressure difference "
          + ", ".join(f"{100 * d:+.2f} %" for d in dev) + f" at {', '.join(f'{1e3 * s:.1f}' for s in ss)} mm")
    bal = {f"slab_h{1e3 * h:g}mm": runs[h][0].balance["error"] for h in hs}
    bal["strip"] = strip.balance["error"]
    for k, v in bal.items():
        print(f"energy balance {k}: error {100 * v:.3f} %")
    # the energy split of the finest run
    e = runs[hs[-1]][0].balance
    print("energy split (finest slab): " + ", ".join(f"{k} {v:.4g} J" for k, v in e["parts"].items())
          + f"; plate work {e['external_work']:.4g} J")
    _plot_convergence(out, hs, runs, strip)
    return dict(convergence=conv, slab_vs_strip=dict(sinkage_mm=(1e3 * ss).tolist(), rel_diff=dev),
                balance_errors=bal, wall_s={f"{1e3 * h:g}mm": runs[h][1] for h in hs},
                n_elements={f"{1e3 * h:g}mm": runs[h][0].n_elements for h in hs})


def study3d(out, quick=False, h=0.05, ks=(1, 2, 4), edge_rim=None, edge="node"):
    """Three-mesh convergence of the 3-D quarter plate model (seed plate and block).

    The coarse mesh is the plate mesh of ``h`` under the plate graded to ``2 h``; the
    medium and fine meshes split every element edge of it into 2 and 4 (each hex into
    8 and 64), so the refinement ratio is exactly 2 everywhere, graded zones included.
    20 mm at 0.05 m/s (the speed before the default became 0.1 m/s; the pressure is
    rate-insensitive there, see docs/fe.md); returns a dict.
    """
    from solver.fe.plate import richardson
    kw = dict(kind="3d", width=0.1, length=0.28, sinkage=0.02, speed=0.05, h_fine=h, h_coarse=2 * h, edge_rim=edge_rim,
              edge=edge)
    if quick:
        kw.update(sinkage=0.004, speed=0.1, block=(0.45, 0.35, 0.2))
    sink = kw["sinkage"]
    runs = {}
    for k in ks:
        _say(f"study3d: quarter plate model, h = {1e3 * h / k:g} mm under the plate (subdivide {k})")
        load0 = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        r = plate_sinkage(subdivide=k, out=Path(out) / f"plate3d_k{k}", name=f"plate3d_k{k}", **kw)
        runs[k] = dict(r=r, wall=time.perf_counter() - t0, cpu=time.process_time() - c0, load=(load0, os.getloadavg()[0]))
        print(f"  h = {1e3 * h / k:g} mm: {r.n_elements} elements, {r.fe.n_steps} steps, CPU {runs[k]['cpu']:.0f} s, wall "
              f"{runs[k]['wall']:.0f} s (load {load0:.1f}); F = {r.force_N[-1]:.1f} N at {1e3 * r.travel_m[-1]:.2f} mm "
              f"travel; energy balance error {100 * r.balance['error']:.3f} %", flush=True)
    ratio = float(ks[1] / ks[0])
    quantities = {"force_at_end_N": [float(runs[k]["r"].force_N[-1]) for k in ks]}
    for f in (0.5, 0.95):
        quantities[f"pressure_at_{1e3 * f * sink:g}mm_kPa"] = [float(runs[k]["r"].pressure_at(f * sink)) / 1e3 for k in ks]
    res = {}
    for name, vals in quantities.items():
        rr = richardson(vals, ratio)
        res[name] = rr
        print(f"3-D convergence of {name}: " + ", ".join(f"{v:.4g}" for v in vals)
              + f" (h = {', '.join(f'{1e3 * h / k:g}' for k in ks)} mm): observed order {rr['order']:.2f}, "
              f"Richardson limit {rr['limit']:.4g}, errors " + ", ".join(f"{100 * e:+.2f} %" for e in rr["errors"]))
    _plot_convergence3d(out, h, ks, runs)
    return dict(results=res, n_elements={k: runs[k]["r"].n_elements for k in ks},
                n_steps={k: runs[k]["r"].fe.n_steps for k in ks}, cpu_s={k: runs[k]["cpu"] for k in ks},
                wall_s={k: runs[k]["wall"] for k in ks}, load={k: runs[k]["load"] for k in ks},
                balance_errors={k: runs[k]["r"].balance["error"] for k in ks})


def edge_study(out, quick=False, hs=(0.05, 0.025, 0.0125), soil="test_field", speed=0.2, edges=("node", "between")):
    """Plate edge on a node row against midway between two rows: a 3-D three-mesh family each.

    The seed plate (280 x 100 mm) and block (1 x 1 x 0.5 m), quarter model, gravity, the
    shipped test-field FE soil (the one the calibration uses), 20 mm at ``speed``; nominal
    element sizes ``hs`` under the plate graded to ``2 h`` (each mesh built from its sizes,
    both edge placements alike). The runs of one size go one after the other in this
    process (interleaved), so their CPU times compare. Richardson extrapolation
    (:func:`solver.fe.fit.richardson`, any ratios) on the node spacing at the edge
    ``sqrt(hx hy)``. Returns a dict.
    """
    from solver.fe.calibrate import SHIPPED_SOILS_FE
    from solver.fe.fit import richardson
    from solver.fe.soilfile import load_fe_soil
    fes = load_fe_soil(SHIPPED_SOILS_FE.get(soil, soil))
    kw = dict(kind="3d", width=0.1, length=0.28, sinkage=0.02, speed=speed, gravity=True, progress=False)
    sinks = (0.002, 0.01, 0.019)
    if quick:
        kw.update(sinkage=0.004, block=(0.45, 0.35, 0.2))
        sinks = (0.001, 0.002, 0.0035)
    runs = {e: [] for e in edges}
    for h in hs:
        for edge in edges:
            _say(f"edge_study: edge {edge}, h = {1e3 * h:g} mm under the plate")
            load0 = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), time.process_time()
            r = plate_sinkage(fes, h_fine=h, h_coarse=2 * h, edge=edge, out=Path(out) / f"edge_{edge}_{1e3 * h:g}",
                              name=f"edge_{edge}_{1e3 * h:g}", **kw)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
            sp = r.params["spacing"]
            row = dict(edge=edge, h_nominal=h, spacing=sp, h_eff=math.sqrt(sp[0] * sp[1]), n_elements=r.n_elements,
                       n_steps=r.fe.n_steps, cpu_s=cpu, wall_s=wall, load=(load0, os.getloadavg()[0]),
                       force_at_end_N=float(r.force_N[-1]), balance_error=float(r.balance["error"]),
                       edge_rim=r.params["edge_rim"],
                       pressures_kPa={f"{1e3 * z:g}": float(r.pressure_at(z)) / 1e3 for z in sinks})
            row["r"] = r
            runs[edge].append(row)
            print(f"  {edge:7s} h = {1e3 * h:5.2f} mm (spacing {1e3 * sp[0]:.2f} x {1e3 * sp[1]:.2f} mm): "
                  f"{r.n_elements} el., {r.fe.n_steps} steps, CPU {cpu:.0f} s (load {load0:.1f}); "
                  + ", ".join(f"p({k} mm) = {v:.1f} kPa" for k, v in row["pressures_kPa"].items())
                  + f", balance {100 * r.balance['error']:.4f} %", flush=True)
    for rows in runs.values():
        for x in rows:
            r = x.pop("r")
            x["curve"] = (np.asarray(r.sinkage_m), np.asarray(r.pressure_Pa))
    return _analyse(out, runs)


def _analyse(out, runs):
    """Analysis and PNG of an edge study with both families (one family: its runs only, to merge with
    the other's edge_study.json and --replot); the curves are dropped from the returned dict."""
    res = None
    if len(runs) >= 2:
        res = _edge_analysis(runs)
        _plot_edge_study(out, runs, res)
    for rows in runs.values():
        for x in rows:
            x.pop("curve")
    return dict(runs=runs) if res is None else dict(runs=runs, richardson=res)


def _pair_limit(h, p, order):
    """Richardson limit of the finer pair of a three-mesh family at ``order``."""
    r = h[1] / h[2]
    return p[2] + (p[2] - p[1]) / (r ** order - 1.0)


def _edge_analysis(runs):
    """Per sinkage: each family's three-mesh Richardson (observed order, limit) and the joint order at
    which the finer pairs of the two placements extrapolate to the same limit (two discretisations of
    one problem with one order and different error constants), with that common limit."""
    from scipy.optimize import brentq

    from solver.fe.fit import richardson
    res = {"node": {}, "between": {}, "joint": {}}
    for key in runs["node"][0]["pressures_kPa"]:
        hp = {}
        for edge, rows in runs.items():
            h = [x["h_eff"] for x in rows]
            p = [x["pressures_kPa"][key] for x in rows]
            hp[edge] = (h, p)
            rr = richardson(h, p)
            res[edge][f"p_{key}mm_kPa"] = rr
            o = "nan" if rr["order"] is None else f"{rr['order']:.2f}"
            q0 = "none" if rr["q0"] is None else f"{rr['q0']:.1f}"
            print(f"edge {edge}: p({key} mm) " + ", ".join(f"{v:.1f}" for v in p)
                  + f" kPa: three-mesh observed order {o}, Richardson limit {q0} kPa", flush=True)
        g = lambda q: _pair_limit(*hp["node"], q) - _pair_limit(*hp["between"], q)   # noqa: E731
        try:
            order = float(brentq(g, 0.2, 4.0))
        except ValueError:
            order = float("nan")
        lim = _pair_limit(*hp["between"], order) if math.isfinite(order) else float("nan")
        err = {e: [100 * (v / lim - 1) for v in hp[e][1]] for e in hp}
        res["joint"][f"p_{key}mm_kPa"] = dict(order=order, limit=lim, errors_pct=err,
                                             limits_at_order1={e: _pair_limit(*hp[e], 1.0) for e in hp})
        print(f"joint: p({key} mm): the finer pairs agree at order {order:.2f}, limit {lim:.1f} kPa; errors node "
              + ", ".join(f"{v:+.1f}" for v in err["node"]) + " %, between "
              + ", ".join(f"{v:+.1f}" for v in err["between"]) + " %", flush=True)
    return res


def _plot_edge_study(out, runs, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.5, 4.8))
    for edge, ls in (("node", "--"), ("between", "-")):
        for i, x in enumerate(runs[edge]):
            s_, p_ = x["curve"]
            a1.plot(1e3 * s_, 1e-3 * p_, ls, color=f"C{i}", label=f"edge {edge}, h = {1e3 * x['h_eff']:.1f} mm")
        for j, key in enumerate(runs[edge][0]["pressures_kPa"]):
            h = [1e3 * x["h_eff"] for x in runs[edge]]
            p = [x["pressures_kPa"][key] for x in runs[edge]]
            a2.plot(h, p, ls + "o", color=f"C{j}", label=f"p({key} mm), edge {edge}")
    for j, key in enumerate(runs["node"][0]["pressures_kPa"]):
        jt = res["joint"][f"p_{key}mm_kPa"]
        if math.isfinite(jt["limit"]):
            a2.plot([0.0], [jt["limit"]], "*", color=f"C{j}", ms=12,
                    label=f"p({key} mm) limit, joint order {jt['order']:.2f}")
    a1.set_xlabel("soil sinkage under the plate [mm]")
    a1.set_ylabel("mean plate pressure [kPa]")
    a1.set_title("280 x 100 mm plate, test-field FE soil: edge on a node row (--) or between rows (-)", fontsize=9)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7)
    a2.set_xlabel("node spacing at the plate edge sqrt(hx hy) [mm]")
    a2.set_ylabel("plate pressure [kPa]")
    a2.set_title("convergence; stars at h = 0: limit where the finer pairs of both placements agree", fontsize=9)
    a2.set_xlim(left=-2)
    a2.set_ylim(bottom=0)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    Path(out).mkdir(parents=True, exist_ok=True)
    fig.savefig(Path(out) / "plate_edge_study.png", dpi=120)
    plt.close(fig)


def replot_edge_study(out):
    """Re-analyse and re-plot an :func:`edge_study` from its ``edge_study.json`` and the runs' CSVs."""
    d = json.loads((Path(out) / "edge_study.json").read_text())
    runs = d["runs"]
    for edge, rows in runs.items():
        for x in rows:
            name = f"edge_{edge}_{1e3 * x['h_nominal']:g}"
            c = np.loadtxt(Path(out) / name / f"{name}_pressure_sinkage.csv", delimiter=",", skiprows=1)
            x["curve"] = (c[:, 1], c[:, 3])
    return _analyse(out, runs)


def _plot_curves(out, fname, title, curves):
    """Pressure against soil sinkage of several runs: ``curves`` = [(result, label, style kwargs)]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for r, label, style in curves:
        ax.plot(1e3 * r.sinkage_m, 1e-3 * r.pressure_Pa, label=label, **style)
    ax.set_xlabel("soil sinkage under the plate [mm]")
    ax.set_ylabel("mean plate pressure [kPa]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(out).mkdir(parents=True, exist_ok=True)
    fig.savefig(Path(out) / fname, dpi=120)
    plt.close(fig)


def _plot_convergence3d(out, h, ks, runs):
    curves = [(runs[k]["r"], f"h = {1e3 * h / k:g} mm ({runs[k]['r'].n_elements} el.)", {}) for k in ks]
    _plot_curves(out, "plate3d_convergence.png",
                 "280 x 100 mm plate, 3-D quarter model, chapter-5 soil: mesh convergence", curves)


def _plot_convergence(out, hs, runs, strip):
    curves = [(runs[h][0], f"slab, h = {1e3 * h:g} mm ({runs[h][0].n_elements} el.)", {}) for h in hs]
    curves.append((strip, f"3-D strip, h = {1e3 * hs[1]:g} mm ({strip.n_elements} el.)",
                   dict(color="k", ls="--", lw=1.0)))
    _plot_curves(out, "plate_convergence.png", "100 mm strip plate on the chapter-5 soil: mesh convergence", curves)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", action="store_true", help="run the verification studies instead of the benchmark")
    ap.add_argument("--study3d", action="store_true", help="run the 3-D three-mesh convergence study")
    ap.add_argument("--edge-study", action="store_true",
                    help="plate edge on a node row against between two rows: a 3-D three-mesh family each")
    ap.add_argument("--edge-rim", type=float, default=None,
                    help="plate edge fade [m] for the studies (default: half an element; 0: sharp edge)")
    ap.add_argument("--edges", nargs="+", choices=("node", "between"), default=["node", "between"],
                    help="--edge-study: the placements to run")
    ap.add_argument("--replot", action="store_true", help="--edge-study: re-analyse the runs in --out (no new runs)")
    ap.add_argument("--edge", choices=("between", "node"), default=None,
                    help="plate edge placement for --study3d (default: node, the subdivided family needs it) and "
                         "--study (default: the plate_sinkage default, between)")
    ap.add_argument("--out", default="bench_out/fe_plate", help="output folder")
    ap.add_argument("--quick", action="store_true", help="small cases (smoke test)")
    ap.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    ap.add_argument("--hs", type=float, nargs=3, default=None, help="the three element sizes of the study [m]")
    a = ap.parse_args(argv)
    if a.edge_study and a.replot:
        res = replot_edge_study(a.out)
    elif a.edge_study:
        res = edge_study(a.out, a.quick, edges=tuple(a.edges), **({"hs": tuple(a.hs)} if a.hs else {}))
    elif a.study3d:
        res = study3d(a.out, a.quick, edge_rim=a.edge_rim, **({"edge": a.edge} if a.edge else {}))
    else:
        res = study(a.out, a.quick, a.hs, a.edge_rim, a.edge) if a.study else bench_plate(a.out, a.quick)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
