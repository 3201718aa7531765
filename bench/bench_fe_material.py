"""Material kernels of the FE module: throughput per branch, and the material-point figures.

    python bench/bench_fe_material.py [--n 200000] [--out docs/img/fe]

    python bench/bench_fe_material.py --per-call [--baseline REV]

``--per-call``: CPU time (``time.process_time``) per call of the scalar kernel ``update_stress`` on
each return-mapping branch, called single-threaded through a first-class function of the engine's
signature (as the engine's element loop calls it), for the earlier implementation kept as
``solver.fe._mdpc_reference`` ("before") and this one, interleaved in the same process, with the
ratio and the largest stress difference relative to the stress scale; with ``--baseline REV``
``solver/fe/material.py`` of git revision REV (loaded into the same process) is the "before".
Also the array kernel ``update_stress_all`` (1 thread, CPU time per element) on a cap state like
the one of ``bench/bench_fe.py``'s "plastic (cap)" case, before and now.

Without ``--per-call``: prints material-point updates per second of the array kernel ``update_stress_all`` (prange) for
the linear elastic law, the cap model staying elastic, returning on the shear surface and
returning on the cap (consistent hardening), each as a ratio to the linear elastic kernel measured
in the same process.  Writes ``fe_mdpc_paths.png`` (hydrostatic compression against the hardening
curve, triaxial stress paths against the surfaces) for both shipped soils, and
``fe_mdpc_dilatancy_cycles.png`` (a single test-field element on rolling-like cycles under the
three flow rules).
"""

import argparse
import importlib.util
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba import prange, types

from solver._jit import njit, pjit
from solver.fe import _mdpc_reference as mref
from solver.fe import material as mat
from solver.fe.element import SIG_UPDATE
from solver.fe.soilfile import FESoil


def _time(fn, reps=5):
    fn()
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(n):
    soil = FESoil.test_field()
    cap = soil.material()
    el = mat.linear_elastic(soil.youngs_modulus, soil.poisson, soil.density)
    Kb, G = cap.props[4], cap.props[5]
    F = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    elem = np.zeros(n, dtype=np.int64)
    rng = np.random.default_rng(0)
    cases = {}
    # elastic increments from a mildly compressed state
    sig0 = np.zeros((n, 6))
    sig0[:, :3] = -50e3
    small = rng.normal(size=(n, 6)) * 1e-7
    cases["linear elastic"] = (el, sig0, small)
    cases["cap model, elastic step"] = (cap, sig0, small)
    # shear: trial beyond the shear line at p = 100 kPa
    p0, t0 = 100e3, soil.cohesion + 100e3 * np.tan(soil.friction_angle)
    s_sh = np.zeros((n, 6))
    s_sh[:, :3] = -p0
    s_sh[:, 2] -= t0 * 0.999
    s_sh[:, :3] += t0 * 0.999 / 3
    dsh = np.zeros((n, 6))
    dsh[:, 2] = -1e-4
    dsh[:, 0] = dsh[:, 1] = 0.5e-4
    cases["cap model, shear return"] = (cap, s_sh, dsh)
    # cap: hydrostatic state at the cap, further compression
    pb = np.interp(0.0, soil.hardening_strain, soil.hardening_yield_stress)
    s_cap = np.zeros((n, 6))
    s_cap[:, :3] = -pb
    dcap = np.zeros((n, 6))
    dcap[:, :3] = -1e-4
    dcap[:, 2] -= 1e-4
    cases["cap model, cap return"] = (cap, s_cap, dcap)
    rows = []
    for name, (m, s0, de) in cases.items():
        table = m.props[None, :].copy()
        sig = s0.copy()
        st = mat.initial_state(n)

        def run():
            sig[:] = s0
            st[:] = 0.0
            mat.update_stress_all(table, elem, sig, st, de, F, 1e-6)

        t = _time(run)
        branches = np.bincount(st[:, 2].astype(int), minlength=6)
        rows.append((name, n / t, branches.argmax(), st[:, 5].mean()))
    base = rows[0][1]
    print(f"material-point updates per second, n = {n} elements, update_stress_all (prange)")
    for name, rate, b, it in rows:
        print(f"  {name:<28} {rate:12.3e} /s   ratio to elastic {rate / base:6.3f}   "
              f"branch {mat.BRANCH_NAMES[b]:<10} mean solver iterations {it:4.1f}")
    print(f"  memory per element: sig 48 B + state {8 * mat.NSTATE} B + props index 8 B")


_SERIAL_SIG = types.float64(types.FunctionType(SIG_UPDATE), types.float64[::1], types.float64[:, ::1],
                            types.float64[:, ::1], types.float64[:, ::1], types.int64,
                            types.float64[:, ::1], types.float64[:, ::1])


@njit(_SERIAL_SIG)
def _serial(upd, props, sig0, de, F, reps, sig, st):
    """reps x n calls of the material kernel ``upd`` through a first-class function (the engine's way)."""
    n = sig0.shape[0]
    it = 0.0
    for _r in range(reps):
        for e in range(n):
            for k in range(6):
                sig[e, k] = sig0[e, k]
            for k in range(st.shape[1]):
                st[e, k] = 0.0
            upd(props, sig[e], st[e], de[e], F, 1e-6)
            it += st[e, 5]
    return it


def _load_material_module(rev):
    """solver/fe/material.py of git revision ``rev`` as a separate module (relative imports made absolute)."""
    root = Path(__file__).resolve().parents[1]
    src = subprocess.run(["git", "-C", str(root), "show", f"{rev}:solver/fe/material.py"], check=True,
                         capture_output=True, text=True).stdout
    src = src.replace("from .._jit import", "from solver._jit import").replace(
        "from ..errors import", "from solver.errors import").replace("from ..model import", "from solver.model import")
    path = Path(tempfile.mkdtemp(prefix="kima_bench_")) / f"material_{rev}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(f"material_{rev}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _branch_cases(soil, n):
    """Per branch: (initial stress (n, 6), strain increments (n, 6)) of small explicit-like increments."""
    rng = np.random.default_rng(0)
    tb = math.tan(soil.friction_angle)
    d = soil.cohesion
    pb = np.interp(soil.initial_vol_plastic_strain, soil.hardening_strain, soil.hardening_yield_stress)
    R = soil.cap_eccentricity
    pa = (pb - R * d) / (1 + R * tb)

    def state(p, t):
        s = np.zeros((n, 6))
        s[:, :3] = -p
        s[:, 2] -= t * 2 / 3
        s[:, :2] += t / 3
        return s

    def compress(dv, dq):
        de = np.zeros((n, 6))
        de[:, :3] = -dv / 3
        de[:, 2] -= dq
        de[:, :2] += dq / 2
        return de * (1 + 0.01 * rng.normal(size=(n, 1)))

    out = {"elastic": (state(0.3 * pa, 0.2 * (d + 0.3 * pa * tb)), rng.normal(size=(n, 6)) * 1e-7)}
    p0 = min(100e3, 0.3 * pa)
    out["shear"] = (state(p0, 0.999 * (d + p0 * tb)), compress(0.0, 1e-4))
    D = d + pa * tb
    al = soil.transition_alpha
    cosb = math.cos(soil.friction_angle)
    pt = pa - 0.3 * al * D * math.sin(soil.friction_angle)
    tt = (1 - al / cosb) * D + math.sqrt((al * D) ** 2 - (pt - pa) ** 2)
    out["transition"] = (state(pt, 0.999 * tt), compress(0.0, 2e-5))
    out["cap"] = (state(pb, 0.0), compress(1e-4, 1e-4))
    kb = soil.youngs_modulus / (3 * (1 - 2 * soil.poisson))
    out["tension"] = (state(-0.9 * d / tb, 0.0), compress(-0.2 * d / tb / kb, 0.0))
    return out


class _Kernel:
    """One implementation of the MDPC update for the timing: label, property-row maker, kernel, NSTATE."""

    def __init__(self, label, mod, upd):
        self.label, self.mod, self.upd = label, mod, upd


def _kernels(baseline):
    if baseline:
        old = _load_material_module(baseline)
        before = _Kernel(baseline, old, old.update_stress)
    else:
        before = _Kernel("before", mat, mref.update_stress_ref)
    return [before, _Kernel("this", mat, mat.update_stress)]


def _props(mod, soil):
    kw = dict(E=soil.youngs_modulus, nu=soil.poisson, rho=soil.density, cohesion=soil.cohesion,
              beta=soil.friction_angle, R=soil.cap_eccentricity, alpha=soil.transition_alpha,
              hardening_strain=soil.hardening_strain, hardening_pb=soil.hardening_yield_stress,
              K=soil.flow_stress_ratio, eps_vol0=soil.initial_vol_plastic_strain, flow=soil.flow)
    if soil.flow == "dilatancy":
        kw.update(dilatancy_angle=soil.dilatancy_angle, dilatancy_cutoff=soil.dilatancy_cutoff)
    return mod.mdpc(**kw).props


def per_call(baseline=None, n=2000, reps=40, only=None):
    """CPU time per update_stress call and branch, this revision against the earlier implementation
    (or ``baseline``, a git revision), interleaved in one process."""
    kers = _kernels(baseline)
    soils = []
    tf = FESoil.test_field()
    for flow in ("dilatancy", "associated", "abaqus"):
        soils.append((f"test_field/{flow}", tf.replace(flow=flow)))
    soils.append(("chapter5/abaqus", FESoil.chapter5()))
    if only:
        soils = [s for s in soils if s[0] in only]
    F = np.eye(3)
    for k in kers:
        if tuple(SIG_UPDATE.args) not in [tuple(x) for x in k.upd.signatures]:
            k.upd.compile(SIG_UPDATE)
    rows = []
    for sname, soil in soils:
        for case, (s0, de) in _branch_cases(soil, n).items():
            usable = [soil.flow != "dilatancy" or "dilatancy" in getattr(k.mod, "FLOW_CODES", {}) for k in kers]
            props = [_props(k.mod, soil) if ok else None for k, ok in zip(kers, usable)]
            out = [None] * len(kers)
            best = [np.inf] * len(kers)
            for rep in range(4):                  # interleaved: before, this, before, this, ...
                for j, k in enumerate(kers):
                    if not usable[j]:
                        continue
                    sig = np.zeros((n, 6))
                    st = np.zeros((n, k.mod.NSTATE))
                    t0 = time.process_time()
                    it = _serial(k.upd, props[j], s0, de, F, 1 if rep == 0 else reps, sig, st)
                    if rep == 0:                  # warm-up pass
                        continue
                    best[j] = min(best[j], time.process_time() - t0)
                    br = np.bincount(st[:, 2].astype(int), minlength=6).argmax()
                    out[j] = (best[j] / (reps * n) * 1e6, mat.BRANCH_NAMES[br], it / (reps * n), sig.copy())
            rows.append((sname, case, out))
    hdr = "  ".join(f"{k.label:>12}" for k in kers)
    print(f"CPU us per update_stress call (single thread, process_time, n = {n} x {reps}); "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"  {'soil/flow':<22} {'case':<11} {'branch':<10} {hdr}   ratio   iters before/now   max |dsig|/scale")
    for sname, case, res in rows:
        cur = res[-1]
        txt = "  ".join(f"{r[0]:12.3f}" if r else f"{'-':>12}" for r in res)
        ratio = diff = its = ""
        if res[0] is not None:
            ratio = f"{res[0][0] / cur[0]:6.2f}x"
            scale = np.max(np.abs(res[0][3]))
            diff = f"{np.max(np.abs(res[0][3] - cur[3])) / scale:.1e}"
            its = f"{res[0][2]:5.1f}"
        print(f"  {sname:<22} {case:<11} {cur[1]:<10} {txt}   {ratio:>6}  {its:>5} / {cur[2]:4.1f}   {diff}")
    engine_cap_state(kers)


@pjit
def _ref_all(props_table, elem_mat, sig, state, deps, F, dt):
    """The array kernel of :func:`solver.fe.material.update_stress_all` on the earlier implementation."""
    for e in prange(sig.shape[0]):
        mref.update_stress_ref(props_table[elem_mat[e]], sig[e], state[e], deps[e], F[e], dt)


def engine_cap_state(kers, n=20, repeat=5):
    """update_stress_all (1 thread) on the state of bench_fe.py's "plastic (cap)" case (n^3 elements,
    200 steps of its compaction + shear velocity field, then one step's strain increment)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_fe

    from solver.fe import box_mesh, load_fe_soil

    h = 0.005
    c = np.linspace(0.0, n * h, n + 1)
    mesh = box_mesh(c, c, c - n * h)
    eng = bench_fe._engine(mesh, load_fe_soil("chapter5_soil.toml").material(), "cap")
    dt = 2e-6
    eng.element_pass(0.0, update=False)
    bench_fe._advance(eng, dt, 200)
    ne = eng.ne
    H = np.ptp(mesh.X[:, 2])
    deps = np.zeros((ne, 6))
    deps[:, 2] = -2.0 / H * dt
    deps[:, 5] = 0.5 * 0.3 / H * dt
    F = np.broadcast_to(np.eye(3), (ne, 3, 3)).copy()
    tab, em = eng.model.props_table, eng.model.mesh.elem_mat
    fns = [_ref_all if k.upd is mref.update_stress_ref else
           (k.mod.update_stress_all if k.mod is not mat or k.upd is mat.update_stress else None) for k in kers]
    nthr = numba.get_num_threads()
    numba.set_num_threads(1)
    best = [np.inf] * len(kers)
    res = [None] * len(kers)
    for _ in range(repeat):
        for j, fn in enumerate(fns):
            s, st = eng.sig.copy(), eng.state.copy()
            t0 = time.process_time()
            fn(tab, em, s, st, deps, F, dt)
            best[j] = min(best[j], time.process_time() - t0)
            res[j] = (s, st)
    numba.set_num_threads(nthr)
    on_cap = np.mean(res[-1][1][:, 2] == 3)
    scale = np.abs(res[0][0]).max()
    print(f"update_stress_all, 1 thread, CPU us per element on the bench_fe cap state ({ne} elements, "
          f"{100 * on_cap:.0f} % on the cap); load average {os.getloadavg()[0]:.2f}")
    for k, b, r in zip(kers, best, res):
        print(f"  {k.label:<12} {1e6 * b / ne:7.3f} us   mean iterations {r[1][:, 5].mean():4.1f}")
    print(f"  ratio {best[0] / best[-1]:.2f}x; max |dsig|/scale {np.abs(res[0][0] - res[-1][0]).max() / scale:.1e}")


def _confine(m, pc, n=50):
    """Hydrostatic compression to p = pc (volumetric strain by secant iteration per increment)."""
    sig, st = np.zeros(6), mat.initial_state()
    one = np.array([-1, -1, -1, 0, 0, 0.0]) / 3
    for target in np.linspace(pc / n, pc, n):
        e = (target + sig[:3].mean()) / m.props[4]
        for _ in range(60):
            s, ss = sig.copy(), st.copy()
            mat.update_stress(m.props, s, ss, one * e, np.eye(3), 1.0)
            r = -s[:3].mean() - target
            if abs(r) < 1e-9 * pc:
                break
            s2, ss2 = sig.copy(), st.copy()
            mat.update_stress(m.props, s2, ss2, one * (e * 1.001 + 1e-12), np.eye(3), 1.0)
            e -= r * (e * 0.001 + 1e-12) / (-s2[:3].mean() - target - r)
        sig, st = s, ss
    return sig, st


def figure(out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    for row, soil in enumerate((FESoil.chapter5(), FESoil.test_field())):
        m = soil.material()
        Kb = m.props[4]
        # hydrostatic compression
        ax = axes[row, 0]
        ev = 0.09 if soil.name.startswith("chapter5") else 0.05
        path = np.zeros((300, 6))
        path[:, :3] = -ev / 3 / 300
        sig, st = mat.run_strain_path(m, path)
        p = -sig[:, :3].mean(axis=1)
        eps = soil.initial_vol_plastic_strain + st[:, 1]
        ax.plot(np.array(soil.hardening_strain) * 100, np.array(soil.hardening_yield_stress) / 1e6, "ko",
                label="hardening curve (file)")
        pl = st[:, 2] == 3
        ax.plot(eps[pl] * 100, p[pl] / 1e6, "C0-", label="kernel, hydrostatic compression")
        ax.set_xlabel(r"volumetric plastic strain $\varepsilon_{vol}^{pl}$ [%]")
        ax.set_ylabel(r"$p$ [MPa]")
        ax.set_yscale("log")
        ax.set_title(f"{soil.name}: hydrostatic compression")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        # triaxial paths (lateral stress held) in the meridional plane
        ax = axes[row, 1]
        pcs = (50e3, 200e3, 500e3) if row == 0 else (20e3, 60e3, 150e3)
        for i, pc in enumerate(pcs):
            s, stt = _confine(m, pc)
            ps, ts = [pc], [0.0]
            for _ in range(300):
                x = 0.0
                for _it in range(30):
                    r = []
                    for xx in (x, x + 1e-8):
                        s2, st2 = s.copy(), stt.copy()
                        mat.update_stress(m.props, s2, st2, np.array([xx, xx, -2.5e-4, 0, 0, 0]), np.eye(3), 1.0)
                        r.append((s2[0] + pc, s2, st2))
                    if abs(r[0][0]) < 1e-7 * pc:
                        break
                    x -= r[0][0] * 1e-8 / (r[1][0] - r[0][0])
                s, stt = r[0][1], r[0][2]
                ps.append(-s[:3].mean())
                ts.append(abs(s[2] - s[0]))
            ax.plot(np.array(ps) / 1e3, np.array(ts) / 1e3, f"C{i}-", lw=1.2, label=f"triaxial, confinement {pc / 1e3:.0f} kPa")
            surf = mat.mdpc_surfaces(m, eps_vol=soil.initial_vol_plastic_strain + stt[1])
            for key, ls in (("shear", "-"), ("transition", "-"), ("cap", "--")):
                pp, tt = surf[key]
                ax.plot(pp / 1e3, tt / 1e3, color=f"C{i}", ls=ls, lw=0.7, alpha=0.7)
        surf0 = mat.mdpc_surfaces(m)
        for key in ("shear", "transition", "cap"):
            pp, tt = surf0[key]
            ax.plot(pp / 1e3, tt / 1e3, "k-", lw=1.5, label="initial surface" if key == "shear" else None)
        ax.set_xlabel("p [kPa]")
        ax.set_ylabel("t = q [kPa] (K = 1)")
        ax.set_title(f"{soil.name}: triaxial paths, thin: surfaces at the end")
        lim = max(ps) / 1e3
        ax.set_xlim(-0.05 * lim, 1.35 * lim)
        ax.set_ylim(0, 1.25 * (lim * np.tan(soil.friction_angle) + soil.cohesion / 1e3))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = Path(out) / "fe_mdpc_paths.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}", file=sys.stderr)


def figure_dilatancy(out, pc=20e3, cycles=12, n=30):
    """Rolling-like single-element cycles of the test-field soil under the three flow rules."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    soil = FESoil.test_field()
    path = mat.rolling_like_path(cycles, n)
    sig0 = np.array([-pc, -pc, -pc, 0, 0, 0.0])
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3))
    cyc = np.arange(1, len(path) + 1) / (3 * n)
    for i, (label, fes) in enumerate((
            ("Abaqus potential (held stress not always reached)", soil.replace(flow="abaqus")),
            ("associated", soil.replace(flow="associated")),
            (f"capped dilatancy (file): psi = {np.degrees(soil.dilatancy_angle):.1f} deg, "
             f"cut-off {soil.dilatancy_cutoff:.0%}", soil))):
        sig, st, de = mat.run_mixed_path(fes.material(), path, 0, -pc, sig0=sig0, strict=fes.flow != "abaqus")
        ev = np.cumsum(de[:, :3].sum(axis=1))
        axes[0].plot(cyc, ev * 100, f"C{i}-", label=label)
        axes[1].plot(cyc, -st[:, 1] * 100, f"C{i}-", label=label)
        axes[2].plot(cyc, st[:, 0] / 1e3, f"C{i}-", label=label)
    axes[1].axhline(soil.dilatancy_cutoff * 100, color="k", ls=":", lw=1, label="dilatancy cut-off")
    axes[0].set_ylabel("total volumetric strain (dilation +) [%]")
    axes[1].set_ylabel(r"dilative volumetric plastic strain $-\varepsilon_{vol}^{pl}$ [%]")
    axes[2].set_ylabel("plastic dissipation [kJ/m$^3$]")
    for ax in axes:
        ax.set_xlabel("rolling-like cycle")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[1].legend(fontsize=7, loc="upper left")
    axes[0].set_title(f"test-field soil, horizontal stress {pc / 1e3:.0f} kPa", fontsize=9)
    axes[1].set_title("per cycle: compression + shear, reversal, unloading", fontsize=9)
    axes[2].set_title("Abaqus' potential: negative dissipation", fontsize=9)
    fig.tight_layout()
    path = Path(out) / "fe_mdpc_dilatancy_cycles.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--out", default="docs/img/fe")
    ap.add_argument("--per-call", action="store_true", help="CPU us per scalar call and branch (only)")
    ap.add_argument("--baseline", default=None, help="git revision of material.py to compare with (--per-call)")
    a = ap.parse_args()
    if a.per_call:
        per_call(a.baseline)
        return
    bench(a.n)
    Path(a.out).mkdir(parents=True, exist_ok=True)
    figure(a.out)
    figure_dilatancy(a.out)


if __name__ == "__main__":
    main()
