"""Benchmark of the FE hex kernel against a plain-numpy version of the same kernel (same process).

Run: ``python bench/bench_fe.py [--n 40] [--steps 5]`` (from the repository root).

Cases, on an ``n^3`` cube mesh of 5 mm elements (64 000 elements for n = 40):

* **elastic**: chapter-5 soil elastic constants as a linear-elastic material;
* **plastic**: the chapter-5 MDPC cap soil under a homogeneous compaction velocity
  field, pre-loaded until (almost) every element returns onto the cap.

For each: element-steps per second of ``solver.fe.element.internal_forces``
(numba, 1 thread and all of numba's threads) and of :func:`numpy_internal_forces`
(numpy kinematics, hourglass and force assembly; numpy Hooke for the elastic case,
the material module's ``update_stress_all`` for the plastic case), their ratio and the
largest difference of the nodal forces (the numpy path is an independent check of
the mode-vector kernel); for the cap case also the CPU time of the material update alone
(``update_stress_all`` on the same state, 1 thread), which splits the element-step into the
material's return mapping and the element's kinematics and forces.  Then the bytes the kernel moves per element-step, the
measured copy bandwidth and what that allows, and the memory per element of an
engine model (and so a 200k-element mesh).

For the multi-thread runs it also prints every thread's share of the CPU time, the busiest
thread's CPU time, CPU/wall and the involuntary context switches per step (``/proc``), which
tell a kernel that does not scale from a machine that gives the threads no free core.

Other modes: ``--compare REV`` times the element pass of git revision REV against the current
one, interleaved in this process (one thread, bit-identity check); ``--hourglass OUT [--only
TEXT ...]`` runs the plate-run hourglass-energy study of docs/fe.md ("Hourglass energy in plate
runs", eleven plate runs of ~25 s CPU each on two worker processes, or those whose label holds a
TEXT) and writes its PNG and JSON to OUT.

Targets (issue 12): >= 3e6 element-steps/s with the cap model on the 2-core machine
(aim 6e6, within ~2x of the memory-bandwidth limit); 200k elements under 4 GB.
The machine may be shared with other jobs: numbers vary with their load.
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

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from solver.fe import ExplicitSettings, FEModel, box_mesh, linear_elastic, load_fe_soil  # noqa: E402
from solver.fe import element as el  # noqa: E402
from solver.fe import material as mat  # noqa: E402
from solver.fe.explicit import _Engine  # noqa: E402

GAM = el.GAMMA


def numpy_internal_forces(eng, dt, material="elastic"):
    """The element pass of :func:`solver.fe.element.internal_forces` in plain numpy.

    Uses the B-matrix form (``b_I = dV/dx_I / V`` from the closed-form volume), the
    Hughes-Winget rotation as batched 3x3 products, the same bulk viscosity and FB
    hourglass control; returns the internal forces (nn, 3) and updates ``eng.sig``,
    ``eng.state``, ``eng.hg`` like the numba kernel.
    """
    conn = eng.model.mesh.conn
    xe, ve = eng.x[conn], eng.v[conn]                          # (ne, 8, 3)

    def grad(x):
        a = np.einsum("kI,eIi->eki", GAM, x) / 8.0
        c = np.cross
        g = np.zeros_like(a)
        g[:, 1] = c(a[:, 2], a[:, 3]) - c(a[:, 5], a[:, 6]) / 3
        g[:, 2] = c(a[:, 3], a[:, 1]) + c(a[:, 4], a[:, 6]) / 3
        g[:, 3] = c(a[:, 1], a[:, 2]) - c(a[:, 4], a[:, 5]) / 3
        g[:, 4] = (c(a[:, 6], a[:, 2]) - c(a[:, 5], a[:, 3])) / 3
        g[:, 5] = (-c(a[:, 6], a[:, 1]) - c(a[:, 3], a[:, 4])) / 3
        g[:, 6] = (c(a[:, 2], a[:, 4]) - c(a[:, 1], a[:, 5])) / 3
        V = 8.0 / 3.0 * np.einsum("eki,eki->e", a[:, 1:7], g[:, 1:7])
        b = np.einsum("kI,eki->eIi", GAM[1:7], g[:, 1:7]) / V[:, None, None]
        return a, b, V
    _, bm, vm = grad(xe - 0.5 * dt * ve)
    a, be, V = grad(xe)
    Gm = dt * np.einsum("eIi,eIj->eij", ve, bm)
    deps = np.stack([Gm[:, 0, 0], Gm[:, 1, 1], Gm[:, 2, 2], 0.5 * (Gm[:, 0, 1] + Gm[:, 1, 0]),
                     0.5 * (Gm[:, 1, 2] + Gm[:, 2, 1]), 0.5 * (Gm[:, 2, 0] + Gm[:, 0, 2])], 1)
    W = 0.5 * (Gm - np.transpose(Gm, (0, 2, 1)))
    eye = np.eye(3)[None]
    R = np.linalg.solve(eye - 0.5 * W, eye + 0.5 * W)
    s = eng.sig
    S = np.stack([s[:, [0, 3, 5]], s[:, [3, 1, 4]], s[:, [5, 4, 2]]], 1)
    S = R @ S @ np.transpose(R, (0, 2, 1))
    s[:] = np.stack([S[:, 0, 0], S[:, 1, 1], S[:, 2, 2], S[:, 0, 1], S[:, 1, 2], S[:, 2, 0]], 1)
    props = eng.model.props_table[0]
    if material == "elastic":
        K, G2 = props[4], 2.0 * props[5]
        tr = deps[:, :3].sum(1)
        s += G2 * deps
        s[:, :3] += ((K - G2 / 3.0) * tr)[:, None]
    else:
        F = np.broadcast_to(np.eye(3), (len(s), 3, 3)).copy()
        mat.update_stress_all(eng.model.props_table, eng.model.mesh.elem_mat, s, eng.state,
                              np.ascontiguousarray(deps), F, dt)
    M = eng.mwave[0]
    rho = props[1] * eng.v0 / V
    c = np.sqrt(M / rho)
    bb = np.einsum("eIi,eIi->e", be, be)
    lbv = math.sqrt(3.0) / np.sqrt(2.0 * bb)
    trd = deps[:, :3].sum(1)
    evd = trd / dt
    pbv = -eng.cp[el.C_BV1] * rho * c * lbv * evd + np.where(
        evd < 0, rho * (eng.cp[el.C_BV2] * lbv * evd) ** 2, 0.0)
    Sg = np.stack([s[:, [0, 3, 5]], s[:, [3, 1, 4]], s[:, [5, 4, 2]]], 1) - pbv[:, None, None] * eye
    fe = -V[:, None, None] * np.einsum("eij,eIj->eIi", Sg, be)
    ks = eng.cp[el.C_HGS] * M * V * bb
    cv = eng.cp[el.C_HGV] * rho * c * V / lbv
    for al in range(4):
        k = 4 + al
        gam = GAM[k][None, :] / 8.0 - np.einsum("ej,eIj->eI", a[:, k], be)       # (ne, 8)
        q = np.einsum("eIi,eI->ei", ve, gam)
        sl = slice(3 * al, 3 * al + 3)
        eng.hg[:, sl] += (ks * dt)[:, None] * q
        eng.hg[:, 12 + 3 * al:15 + 3 * al] = cv[:, None] * q
        Q = eng.hg[:, sl] + cv[:, None] * q
        fe -= gam[:, :, None] * Q[:, None, :]
    f = np.zeros_like(eng.x)
    np.add.at(f, conn, fe)
    return f


def _engine(mesh, material, name):
    model = FEModel(mesh, [material])
    eng = _Engine(model, ExplicitSettings(t_end=1.0))
    H = np.ptp(mesh.X[:, 2])
    eng.v[:, 2] = -2.0 * (mesh.X[:, 2] - mesh.X[:, 2].min()) / H    # compaction, 2 1/s
    eng.v[:, 0] = 0.3 * (mesh.X[:, 2] - mesh.X[:, 2].min()) / H     # plus shear
    return eng


def _advance(eng, dt, nsteps):
    for _ in range(nsteps):
        eng.x += dt * eng.v
        eng.element_pass(dt)            # element pass + node gather (two parallel regions)


def _task_times():
    """Per-thread CPU seconds and involuntary context switches of this process (Linux ``/proc``).

    Returns ``{tid: (cpu_s, nonvoluntary_switches)}``, or ``{}`` where ``/proc`` is missing.
    """
    out = {}
    try:
        tck = os.sysconf("SC_CLK_TCK")
        for t in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{t}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
            with open(f"/proc/self/task/{t}/status") as fh:
                inv = [int(ln.split()[1]) for ln in fh if ln.startswith("nonvoluntary_ctxt_switches")]
            out[t] = ((int(f[11]) + int(f[12])) / tck, inv[0] if inv else 0)
    except (OSError, ValueError, IndexError):
        return {}
    return out


def _rate(fn, ne, steps, repeat=3):
    """Timing of ``fn`` (one element-step of ``ne`` elements per call), best of ``repeat``.

    Returns a dict: ``rate`` element-steps per wall second, ``cpu`` process CPU seconds per
    element-step, ``busiest`` the CPU seconds per element-step of the busiest thread (over all
    repeats; /proc, 10 ms resolution: what the wall time would be on free cores),
    ``split`` every thread's share of the CPU time and ``preempt`` the involuntary context
    switches per step (another job took the core).
    """
    best, cpu = math.inf, math.inf
    t_a = _task_times()
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            fn()
        best = min(best, (time.perf_counter() - t0) / steps)
        cpu = min(cpu, (time.process_time() - c0) / steps)
    t_b = _task_times()
    d = {t: (t_b[t][0] - t_a[t][0], t_b[t][1] - t_a[t][1]) for t in t_b if t in t_a}
    busy = sorted((c for c, _ in d.values() if c > 0.0), reverse=True)
    total = sum(busy)
    nst = steps * repeat
    return {"rate": ne / best, "cpu": cpu / ne,
            "busiest": busy[0] / (nst * ne) if busy else math.nan,
            "split": [c / total for c in busy] if total > 0 else [],
            "preempt": sum(i for _, i in d.values()) / nst}


def _material_cpu(eng, dt, repeat=3):
    """CPU seconds per element of the material update alone (1 thread) on the engine's state.

    The strain increment is the benchmark's homogeneous velocity field times dt (compaction
    -2/H, shear 0.3/H), F the identity (what the engine hands a non-hyperelastic material).
    """
    numba.set_num_threads(1)
    H = np.ptp(eng.model.mesh.X[:, 2])
    deps = np.zeros((eng.ne, 6))
    deps[:, 2] = -2.0 / H * dt
    deps[:, 5] = 0.5 * 0.3 / H * dt
    F = np.broadcast_to(np.eye(3), (eng.ne, 3, 3)).copy()
    best = math.inf
    for _ in range(repeat):
        s, st = eng.sig.copy(), eng.state.copy()
        c0 = time.process_time()
        mat.update_stress_all(eng.model.props_table, eng.model.mesh.elem_mat, s, st, deps, F, dt)
        best = min(best, time.process_time() - c0)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return best / eng.ne


def _bandwidth():
    a = np.ones(50_000_000)
    b = np.empty_like(a)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t0)
    return 2 * a.nbytes / best          # read + write


def _bytes_per_element_step(eng):
    ne, nn = eng.ne, eng.nn
    per_elem = (eng.model.mesh.conn.itemsize * 8 + 2 * 8 * (6 + eng.state.shape[1] + el.NHG)
                + 8 * 6                                    # conn, sig/state/hg r+w, scalars
                + 2 * 8 * 24 + eng.nent.itemsize * 8)      # force buffer write + gather read, map
    per_node = 8 * (3 + 3 + 3) + eng.nptr.itemsize          # x, v read; f write; map pointer
    return per_elem + per_node * nn / ne


def _memory_per_element(eng):
    arrs = [eng.sig, eng.state, eng.hg, eng.edt, eng.vol, eng.v0, eng.j0inv, eng.mscale,
            eng.fe, eng.nptr, eng.nent, eng.u, eng.x, eng.v, eng.fint, eng.fext, eng.fx_prev,
            eng.react, eng.m, eng.m_phys, eng.fgrav, eng.mask, eng.val, eng.model.mesh.X,
            eng.model.mesh.conn, eng.model.mesh.elem_mat]
    return sum(a.nbytes for a in arrs) / eng.ne


def _element_module_at(rev):
    """``solver/fe/element.py`` of git revision ``rev``, imported as a separate module.

    Its kernels compile afresh (tens of seconds); the revision's ``internal_forces`` must take
    the same arguments as the current one.
    """
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:solver/fe/element.py"],
                         capture_output=True, text=True, check=True).stdout
    src = src.replace("from .._jit import", "from solver._jit import")
    path = Path(tempfile.mkdtemp(prefix="bench_fe_")) / "element_at_rev.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("element_at_rev", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def compare(rev, mesh, soil, elastic, repeat=8):
    """Element pass of revision ``rev`` against the current one, interleaved in this process.

    One thread, the benchmark's cases with a random velocity perturbation on top (so that the
    hourglass and rotation terms work); both passes start from copies of the same state. Prints
    the best CPU time per element-step of each, their ratio, and whether the nodal forces,
    stresses, states, hourglass forces, time steps and volumes are bit-identical (else the
    largest relative difference).
    """
    old = _element_module_at(rev)
    numba.set_num_threads(1)
    rng = np.random.default_rng(1)
    for label, material, kind in (("elastic", elastic, "elastic"), ("plastic (cap)", soil, "cap")):
        eng = _engine(mesh, material, label)
        eng.v += 0.05 * rng.standard_normal(eng.v.shape)
        dt = 2e-6
        eng.element_pass(0.0, update=False)
        _advance(eng, dt, 30 if kind == "cap" else 2)
        eng.cp[el.C_DT], eng.cp[el.C_UPD] = dt, 1.0

        def one(mod):
            st = (eng.sig.copy(), eng.state.copy(), eng.hg.copy(), eng.edt.copy(), eng.vol.copy())
            fe = eng.fe.copy()
            c0 = time.process_time()
            mod.internal_forces((eng.x, eng.v, fe), eng.elems, eng.mats, st, eng.cp, eng.upd)
            return time.process_time() - c0, (fe,) + st
        one(old), one(el)
        c_old, c_new = math.inf, math.inf
        for _ in range(repeat):
            c, a = one(old)
            c_old = min(c_old, c)
            c, b = one(el)
            c_new = min(c_new, c)
        # columns of the hourglass rows both revisions have (a newer one may add slots)
        nh = min(getattr(old, "NHG", el.NHG), el.NHG)
        a = a[:3] + (a[3][:, :nh],) + a[4:]
        b = b[:3] + (b[3][:, :nh],) + b[4:]
        same = all(np.array_equal(p, q) for p, q in zip(a, b))
        diff = max(float(np.abs(p - q).max() / max(np.abs(p).max(), 1e-300)) for p, q in zip(a, b))
        print(f"  {label:14s} element pass, 1 thread: {rev} {1e6 * c_old / eng.ne:6.3f} us CPU, "
              f"current {1e6 * c_new / eng.ne:6.3f} us CPU per element-step -> "
              f"{c_old / c_new:5.3f}x; results "
              + ("bit-identical" if same else f"differ by up to {diff:.1e} (relative)")
              + f"; load {os.getloadavg()[0]:.1f}")
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


#: the hourglass study's runs: label, soil file, element size under the plate [m], engine settings
HG_CASES = (
    ("test-field, 14 mm (c_s 0.05, c_v 0.05)", "test_field_soil.toml", 0.014, {}),
    ("test-field, 14 mm, c_s 0.02", "test_field_soil.toml", 0.014, {"hourglass_stiffness": 0.02}),
    ("test-field, 14 mm, c_s 0.15", "test_field_soil.toml", 0.014, {"hourglass_stiffness": 0.15}),
    ("test-field, 14 mm, c_v 0", "test_field_soil.toml", 0.014, {"hourglass_viscous": 0.0}),
    ("test-field, 10 mm", "test_field_soil.toml", 0.010, {}),
    ("test-field, 20 mm", "test_field_soil.toml", 0.020, {}),
    ("test-field, 14 mm, associated flow", "associated", 0.014, {}),
    ("chapter-5 soil, 14 mm", "chapter5_soil.toml", 0.014, {}),
    ("test-field, 20 mm, tangent 0.1", "test_field_soil.toml", 0.020, {"hourglass_tangent": 0.1}),
    ("test-field, 14 mm, tangent 0.1", "test_field_soil.toml", 0.014, {"hourglass_tangent": 0.1}),
    ("test-field, 10 mm, tangent 0.1", "test_field_soil.toml", 0.010, {"hourglass_tangent": 0.1}),
)
HG_BLOCK = (0.5, 0.5, 0.3)
HG_SINKAGE = 0.012


def _hourglass_case(case):
    """One plate run of the hourglass study (run in a worker process, one thread)."""
    import dataclasses

    from solver.fe.plate import plate_mesh, plate_sinkage
    label, soilfile, h, kw = case
    if soilfile == "associated":
        soil = dataclasses.replace(load_fe_soil("test_field_soil.toml"), flow="associated",
                                   dilatancy_angle=None, dilatancy_cutoff=None)
    else:
        soil = load_fe_soil(soilfile)
    c0 = time.process_time()
    r = plate_sinkage(soil=soil, width=0.1, sinkage=HG_SINKAGE, h_fine=h, h_coarse=0.05,
                      block=HG_BLOCK, progress=False, threads=1, **kw)
    mesh, (a, b) = plate_mesh("3d", width=0.1, h_fine=h, h_coarse=0.05, block=HG_BLOCK)
    xc = mesh.X[mesh.conn].mean(axis=1)
    top = xc[:, 2].max()
    w = r.fe.hourglass_work
    # elements under the plate edge: centre within one element size of an edge line, inside
    # the footprint grown by one element, in the top two layers
    near_x = (np.abs(xc[:, 0] - a) < h) & (xc[:, 1] < b + h)
    near_y = (np.abs(xc[:, 1] - b) < h) & (xc[:, 0] < a + h)
    edge = (near_x | near_y) & (xc[:, 2] > top - 2 * h)
    under = (xc[:, 0] < a - h) & (xc[:, 1] < b - h) & (xc[:, 2] > top - 2 * h)
    H = r.fe.history
    E = r.energies
    return {"label": label, "h": h, "n_elements": r.n_elements, "cpu_s": time.process_time() - c0,
            "internal_J": E["internal"], "hourglass_J": E["hourglass"], "plastic_J": E["plastic"],
            "fraction": E["hourglass"] / E["internal"],
            "p10_kPa": r.pressure_at(0.01) / 1e3, "balance": E["balance_error"],
            "edge_share": float(w[edge].sum() / w.sum()), "under_share": float(w[under].sum() / w.sum()),
            "edge_elems": int(edge.sum()),
            "t": H["time_s"].tolist(), "frac_hist": (H["hourglass_J"] / np.maximum(H["internal_J"], 1e-30)).tolist(),
            "sink_t": r.time_s.tolist(), "sink": r.sinkage_m.tolist(),
            "xc": xc.tolist() if not kw and soilfile == "test_field_soil.toml" and h == 0.014 else None,
            "w_density": (w / mesh.volumes()).tolist() if not kw and soilfile == "test_field_soil.toml" and h == 0.014 else None,
            "edge_xy": (a, b)}


def hourglass_study(out, only=None):
    """Where the hourglass energy of a plate run comes from (docs/fe.md "Hourglass energy").

    Quarter-model plate runs (100 x 280 mm plate, 0.5 x 0.5 x 0.3 m block, 12 mm) of the
    test-field soil at 14 mm and the variants of :data:`HG_CASES` (hourglass coefficients,
    element size, flow rule, soil), two worker processes of one thread each. Prints per run the
    hourglass energy as a fraction of the internal energy, the plate pressure at 10 mm, the
    share of the hourglass work in the elements under the plate edge and under the plate, and
    writes ``fe_hourglass_study.png`` and ``fe_hourglass_study.json`` to ``out``. ``only``: run
    just the cases whose label contains one of these strings (the default run at 14 mm always).
    """
    import json
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = []
    # spawn, not fork: this process has the OpenMP runtime running (GNU OpenMP refuses a fork)
    cases = [c for k, c in enumerate(HG_CASES) if k == 0 or not only or any(o in c[0] for o in only)]
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        for r in tqdm(ex.map(_hourglass_case, cases), total=len(cases), file=sys.stderr,
                      desc="hourglass study plate runs"):
            res.append(r)
    print(f"{'run':42s} {'elements':>8s} {'E_hg/E_int':>10s} {'p(10 mm)':>10s} {'edge share':>10s} "
          f"{'under plate':>11s} {'balance':>8s}")
    for r in res:
        print(f"{r['label']:42s} {r['n_elements']:8d} {100 * r['fraction']:9.2f}% {r['p10_kPa']:7.1f} kPa "
              f"{100 * r['edge_share']:9.1f}% {100 * r['under_share']:10.1f}% {100 * r['balance']:7.3f}%")
    fig, ax = plt.subplots(1, 2, figsize=(13, 6.2))
    for r in res:
        s = np.interp(r["t"], r["sink_t"], r["sink"])
        ax[0].plot(1e3 * s, 100 * np.asarray(r["frac_hist"]), label=r["label"])
    ax[0].set_xlabel("soil sinkage under the plate [mm]")
    ax[0].set_ylabel("hourglass energy / internal energy [%]")
    ax[0].set_title("Hourglass energy share during loading")
    ax[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=2)
    ax[0].grid(alpha=0.3)
    base = next(r for r in res if r["xc"] is not None)
    xc, wd = np.asarray(base["xc"]), np.asarray(base["w_density"])
    lay = xc[:, 2] > xc[:, 2].max() - 1e-9 - 0.5 * base["h"]
    sc = ax[1].scatter(1e3 * xc[lay, 0], 1e3 * xc[lay, 1], c=wd[lay] / 1e3, s=40, marker="s",
                       cmap="viridis")
    a, b = base["edge_xy"]
    ax[1].plot([0, 1e3 * a, 1e3 * a], [1e3 * b, 1e3 * b, 0], "r-", lw=1.5, label="plate edge")
    ax[1].set_xlim(0, 1e3 * (a + 0.08))
    ax[1].set_ylim(0, 1e3 * (b + 0.08))
    ax[1].set_aspect("equal")
    ax[1].set_xlabel("x [mm]")
    ax[1].set_ylabel("y [mm]")
    ax[1].set_title("hourglass work in the top element layer\n" + base["label"], fontsize=10)
    ax[1].legend(loc="upper right", fontsize=8)
    fig.colorbar(sc, ax=ax[1], label="hourglass work per volume [kJ/m$^3$]")
    fig.tight_layout()
    fig.savefig(out / "fe_hourglass_study.png", dpi=110)
    slim = [{k: v for k, v in r.items() if k not in ("xc", "w_density", "t", "frac_hist", "sink_t", "sink")}
            for r in res]
    (out / "fe_hourglass_study.json").write_text(json.dumps(slim, indent=1))
    print(f"  wrote {out / 'fe_hourglass_study.png'} and fe_hourglass_study.json")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="elements per cube edge (default 40)")
    ap.add_argument("--steps", type=int, default=5, help="timed steps per repeat")
    ap.add_argument("--compare", metavar="REV", default=None,
                    help="only compare the element pass with the one of git revision REV "
                         "(interleaved, one thread, bit-identity check)")
    ap.add_argument("--hourglass", metavar="OUT", default=None,
                    help="run the hourglass-energy study of plate runs instead, PNG/JSON to OUT")
    ap.add_argument("--only", nargs="+", default=None, metavar="TEXT",
                    help="with --hourglass: only the cases whose label contains one of these (and the default run)")
    args = ap.parse_args(argv)
    if args.hourglass:
        hourglass_study(args.hourglass, args.only)
        return
    n, h = args.n, 0.005
    c = np.linspace(0.0, n * h, n + 1)
    mesh = box_mesh(c, c, c - n * h)
    soil = load_fe_soil("chapter5_soil.toml").material()
    elastic = linear_elastic(soil.props[2], soil.props[3], soil.props[1])
    nthr = numba.config.NUMBA_NUM_THREADS
    if args.compare:
        print(f"FE element pass: {args.compare} against the current code, {mesh.n_elements} "
              f"elements; load average {os.getloadavg()[0]:.2f}")
        compare(args.compare, mesh, soil, elastic)
        return
    print(f"FE hex kernel benchmark: {mesh.n_elements} elements, {nthr} numba threads "
          "(on a shared machine other jobs' load changes the numbers); load average "
          f"{os.getloadavg()[0]:.2f}")
    for label, material, kind in (("elastic", elastic, "elastic"), ("plastic (cap)", soil, "cap")):
        eng = _engine(mesh, material, label)
        dt = 2e-6
        eng.element_pass(0.0, update=False)
        _advance(eng, dt, 200 if kind == "cap" else 2)
        if kind == "cap":
            on_cap = float(np.mean(eng.state[:, 2] == 3))
            print(f"  {label}: {100 * on_cap:.0f} % of the elements return onto the cap per step")
        tm = {}
        for thr in sorted({1, nthr}):
            numba.set_num_threads(thr)
            tm[thr] = _rate(lambda: _advance(eng, dt, 1), eng.ne, args.steps)
        numba.set_num_threads(nthr)
        # numpy path on copies of the same state: forces agree?
        sig0, st0, hg0 = eng.sig.copy(), eng.state.copy(), eng.hg.copy()
        eng.x += dt * eng.v
        eng.element_pass(dt)
        f_nb = eng.fint.copy()
        eng.sig[:], eng.state[:], eng.hg[:] = sig0, st0, hg0
        f_np = numpy_internal_forces(eng, dt, kind)
        err = np.abs(f_np - f_nb).max() / np.abs(f_nb).max()
        t_np = _rate(lambda: numpy_internal_forces(eng, dt, kind), eng.ne, 1, repeat=2)
        for thr, t in tm.items():
            r = t["rate"]
            print(f"  {label:14s} numba {thr} thread(s): {r:10.3e} element-steps/s wall "
                  f"({1e6 / r:6.3f} us/element-step wall, {1e6 * t['cpu']:6.3f} us CPU)")
            if thr > 1:
                split = "/".join(f"{100 * c:.0f}" for c in t["split"][:thr + 1])
                print(f"  {label:14s}   {thr} threads: busiest thread {1e6 * t['busiest']:6.3f} us CPU "
                      f"per element-step (-> {1.0 / t['busiest']:.2e} /s on free cores), CPU split "
                      f"{split} %, CPU/wall {t['cpu'] * r:4.2f} (2 = both threads ran all the time), "
                      f"{t['preempt']:.0f} preemptions per step, load {os.getloadavg()[0]:.1f}")
        best = max(t["rate"] for t in tm.values())
        c1 = tm[1]["cpu"]
        print(f"  {label:14s} numpy          : {t_np['rate']:10.3e} element-steps/s wall "
              f"({1e6 * t_np['cpu']:6.3f} us CPU) -> numba/numpy {best / t_np['rate']:5.1f}x wall, "
              f"{t_np['cpu'] / c1:5.1f}x CPU; max force difference {err:.1e} (relative)")
        print(f"  {label:14s} 1-thread CPU time projected to {nthr} idle cores: "
              f"{nthr / c1:.2e} element-steps/s")
        if kind == "cap":
            c_mat = _material_cpu(eng, dt)
            print(f"  {label:14s} of which the material update alone (update_stress_all, 1 thread): "
                  f"{1e6 * c_mat:6.3f} us CPU per element -> element kinematics/forces "
                  f"{1e6 * (c1 - c_mat):6.3f} us")
    bw = _bandwidth()
    bpe = _bytes_per_element_step(eng)
    mem = _memory_per_element(eng)
    print(f"  kernel traffic ~{bpe:.0f} B per element-step; measured copy bandwidth "
          f"{bw / 1e9:.1f} GB/s -> bandwidth limit ~{bw / bpe:.2e} element-steps/s "
          "(if nothing stayed in cache)")
    print(f"  memory: {mem:.0f} B per element in the engine arrays -> 200k elements "
          f"{mem * 2e5 / 1e9:.2f} GB (target < 4 GB)")
    print(f"  load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
