"""Mesh study: the rigid wheel towed on the fitted test-field soil under three hourglass controls.

    python bench/bench_fe_roll_hourglass.py --out DIR [--workers 2] [--cases NAME ...]

The rigid Table 4.1 wheel towed at 34 kN on the 3-D half strip of ``test_field_fitted`` (0.3 m
after the 0.15 s load and 0.1 s speed ramps, soil mass-scaled to 2.2e-4 s, as the towed tests of
docs/fe_rolling.md) on the coarse, default and fine meshes (25, 12.5, 8.33 mm under the track),
with the elastic-scaled hourglass stiffness (c_s = 0.05, the default), c_s = 0.01 / 0.02 / 0.15 /
0 on the coarse mesh, and the tangent-scaled stiffness (``hourglass_tangent`` 0.01 and 0.1,
docs/fe.md "Tangent-scaled hourglass stiffness"). Each case writes ``DIR/<case>/row.json`` and its
history CSV/PNG; a case whose ``row.json`` exists is read, not run again (the study resumes).
Printed: per case the steady towed force, sinkage and rut, the soil steps and the CPU time, and
each control's mesh spread (default against coarse, fine against default) and its cost against the
elastic control's on the same mesh (the soil steps; the CPU ratio only holds for runs made under the
same load); written: ``hourglass_rolling.csv`` and ``.png``.
"""

import argparse
import json
import sys
import time
from pathlib import Path

#: case name -> (mesh, engine settings)
CASES = {
    "coarse_elastic": ("coarse", {}),
    "default_elastic": ("default", {}),
    "fine_elastic": ("fine", {}),
    "coarse_cs0.00": ("coarse", {"hourglass_stiffness": 0.0}),
    "coarse_cs0.01": ("coarse", {"hourglass_stiffness": 0.01}),
    "coarse_cs0.02": ("coarse", {"hourglass_stiffness": 0.02}),
    "coarse_cs0.15": ("coarse", {"hourglass_stiffness": 0.15}),
    "default_cs0.01": ("default", {"hourglass_stiffness": 0.01}),
    "coarse_tangent0.01": ("coarse", {"hourglass_tangent": 0.01}),
    "default_tangent0.01": ("default", {"hourglass_tangent": 0.01}),
    "coarse_tangent0.1": ("coarse", {"hourglass_tangent": 0.1}),
    "default_tangent0.1": ("default", {"hourglass_tangent": 0.1}),
    "fine_tangent0.1": ("fine", {"hourglass_tangent": 0.1}),
}
#: the element size under the track of each mesh [m]
H = {"coarse": 0.025, "default": 0.0125, "fine": 0.0125 / 1.5}


def run_case(name, out):
    """One case of :data:`CASES` (one thread); its row (forces [N], lengths [m], CPU [s])."""
    from solver.fe.rolling import roll
    mesh, extra = CASES[name]
    folder = Path(out) / name
    done = folder / "row.json"
    if done.exists():
        return json.loads(done.read_text())
    w0 = time.perf_counter()
    r = roll(soil="test_field_fitted", load=34e3, slip=None, plane_strain=False, mesh=mesh, travel=0.3,
             mass_scaling_dt=2.2e-4, load_time=0.15, ramp_time=0.1, out=folder, name="rigid_towed", threads=1,
             progress=False, **extra)
    row = dict(mesh=mesh, Fx=-r.steady["Fx_N"], rut=r.rut_depth_m, sink=r.steady["sinkage_m"], status=r.status,
               n_el=r.n_elements, wall=time.perf_counter() - w0,
               **{k: r.params.get(k) for k in ("cpu_s", "n_steps", "energy_balance_error", "kinetic_to_internal")},
               extra=extra)
    folder.mkdir(parents=True, exist_ok=True)
    done.write_text(json.dumps(row, indent=1, default=str))
    return row


def _control(extra):
    if "hourglass_tangent" in extra:
        return f"tangent, floor {extra['hourglass_tangent']:g}"
    return f"elastic, c_s {extra.get('hourglass_stiffness', 0.05):g}"


def report(rows, out):
    """Print the table, the mesh spreads and the cost ratios; write the CSV and the PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    cols = ("case", "control", "mesh", "h_m", "Fx_N", "sinkage_m", "rut_m", "status", "n_steps", "cpu_s",
            "energy_balance_error")
    lines = [",".join(cols)]
    print(f"{'case':22s} {'control':22s} {'h [mm]':>7s} {'Fx [kN]':>8s} {'sink [mm]':>9s} {'rut [mm]':>8s} "
          f"{'steps':>6s} {'CPU [s]':>8s}")
    for name, r in rows.items():
        ctl = _control(r["extra"])
        print(f"{name:22s} {ctl:22s} {1e3 * H[r['mesh']]:7.2f} {r['Fx'] / 1e3:8.2f} {1e3 * r['sink']:9.1f} "
              f"{1e3 * r['rut']:8.1f} {r['n_steps']:6d} {r['cpu_s']:8.0f}")
        lines.append(",".join(str(v) for v in (name, ctl, r["mesh"], H[r["mesh"]], r["Fx"], r["sink"], r["rut"],
                                               r["status"], r["n_steps"], r["cpu_s"], r["energy_balance_error"])))
    (out / "hourglass_rolling.csv").write_text("\n".join(lines) + "\n")
    series = {}
    for r in rows.values():
        series.setdefault(_control(r["extra"]), []).append(r)
    for ctl, rs in series.items():
        rs.sort(key=lambda r: -H[r["mesh"]])
        for a, b in zip(rs, rs[1:]):
            print(f"  {ctl:22s} {b['mesh']:>7s} against {a['mesh']:7s}: Fx {100 * (b['Fx'] / a['Fx'] - 1):+6.1f} %, "
                  f"sinkage {100 * (b['sink'] / a['sink'] - 1):+6.1f} %")
    base = {r["mesh"]: r for r in series.get("elastic, c_s 0.05", [])}
    for ctl, rs in series.items():
        if ctl.startswith("tangent"):
            for r in rs:
                if r["mesh"] in base:
                    b = base[r["mesh"]]
                    print(f"  cost of {ctl} on the {r['mesh']} mesh against the elastic control: steps "
                          f"{r['n_steps'] / b['n_steps']:.2f} x, CPU {r['cpu_s'] / b['cpu_s']:.2f} x (each run's "
                          "own CPU time: comparable only if the runs shared the cores alike)")
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    for ctl, rs in series.items():
        if len(rs) < 2:
            continue
        h = [1e3 * H[r["mesh"]] for r in rs]
        ax[0].plot(h, [r["Fx"] / 1e3 for r in rs], "o-", label=ctl)
        ax[1].plot(h, [1e3 * r["sink"] for r in rs], "o-", label=ctl)
    cs = sorted((r for r in rows.values() if r["mesh"] == "coarse" and "hourglass_tangent" not in r["extra"]),
                key=lambda r: r["extra"].get("hourglass_stiffness", 0.05))
    for r in cs:
        c = r["extra"].get("hourglass_stiffness", 0.05)
        ax[0].annotate(f"c_s {c:g}", (25.0, r["Fx"] / 1e3), textcoords="offset points", xytext=(6, 0), fontsize=7,
                       va="center")
        ax[0].plot([25.0], [r["Fx"] / 1e3], "k.", ms=4)
    for a, lab in ((ax[0], "steady towed (resisting) force [kN]"), (ax[1], "steady sinkage [mm]")):
        a.set_xlabel("soil element size under the track h [mm]")
        a.set_ylabel(lab)
        a.set_xlim(0, 32)
        a.grid(alpha=0.3)
        a.legend(fontsize=8, title="hourglass stiffness", title_fontsize=8)
    fig.suptitle("rigid wheel towed at 34 kN on the fitted test-field soil, 0.3 m, 3-D half strip: "
                 "mesh and hourglass control", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "hourglass_rolling.png", dpi=110)
    print(f"  wrote {out / 'hourglass_rolling.csv'} and hourglass_rolling.png")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, metavar="DIR", help="output folder (resumable)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), metavar="NAME",
                    help="cases to run (default all)")
    args = ap.parse_args(argv)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"rigid towed wheel, {len(args.cases)} cases on {args.workers} workers ...", file=sys.stderr)
    rows = {}
    with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        futs = {name: ex.submit(run_case, name, out) for name in args.cases}
        for name in tqdm(args.cases, file=sys.stderr, desc="rolling runs"):
            rows[name] = futs[name].result()
    report(rows, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
