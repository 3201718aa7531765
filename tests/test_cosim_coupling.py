"""The one coupling update (solver.cosim.coupling) and the three paths that use it.

The kernels are checked against numpy's linear algebra; the generic master (Python ``Coupler``)
and the compiled excavator master (numba ``advance``) against a closed-form re-derivation of the
linearly implicit update for the excavator on linear tires, and against each other.  The FMU paths
(compiled loop through Python, the numba FMU loop) and the SSP run are compared in
tests/test_cosim_fmu.py.
"""

import math

import numpy as np
import pytest

from solver.contract import CHANNELS
from solver.cosim import Excavator, ExcavatorParams, LinearTire, LinearTireParams, MasterConfig, run
from solver.cosim.base import G_ACC
from solver.cosim.coupling import (Coupler, add_tire_forces, implicit_matrix, lu_factor, record_row, solve_small,
                                   velocity_increment)
from solver.cosim.master import _record_names

_NOUT = len(CHANNELS)


def _random_system(rng, nw=3, n=7):
    G = rng.normal(size=(nw, 4, n))
    G[rng.random(G.shape) < 0.3] = 0.0                  # sparse rows, as the models' maps are
    J = rng.normal(size=(nw, 4, 4)) * 1e3
    Y = rng.normal(size=(nw, _NOUT)) * 1e4
    mz = np.zeros((nw, n))
    mz[:, n - 1] = 1.0
    mz[0, 0] = -0.5
    B = rng.normal(size=(n, n))
    M = B @ B.T + n * np.eye(n)
    return G, J, Y, mz, M


def test_kernels_equal_numpy_linear_algebra():
    rng = np.random.default_rng(11)
    h = 1e-3
    for nw, n in ((1, 2), (3, 7), (4, 10)):
        G, J, Y, mz, M = _random_system(rng, nw, n)
        Q0 = rng.normal(size=n)
        Q = Q0.copy()
        add_tire_forces(Q, G, Y, mz)
        G2 = G.reshape(nw * 4, n)
        wrench = Y[:, [CHANNELS.index(c) for c in ("Fx", "Fy", "Fz", "My")]].ravel()
        np.testing.assert_allclose(Q, Q0 + G2.T @ wrench + Y[:, CHANNELS.index("Mz")] @ mz, rtol=1e-12, atol=1e-9)
        A = M.copy()
        implicit_matrix(A, G, J, h)
        A_ref = M - h * np.einsum("wia,wij,wjb->ab", G, J, G)
        np.testing.assert_allclose(A, A_ref, rtol=1e-13, atol=1e-12 * np.max(np.abs(A_ref)))
        # rows exchanged so that the elimination must pivot
        A_ref = A_ref[::-1].copy()
        LU, piv = A_ref.copy(), np.empty(n, np.int64)
        assert lu_factor(LU, piv)
        b = Q.copy()
        velocity_increment(LU, piv, b, h)
        np.testing.assert_allclose(b, np.linalg.solve(A_ref, h * Q), rtol=1e-11, atol=1e-14)
    assert not lu_factor(np.zeros((3, 3)), np.empty(3, np.int64))
    assert not solve_small(np.ones((2, 2)), np.ones(2))


def test_record_row_writes_the_master_layout():
    mech = Excavator()
    names = _record_names(mech)
    rng = np.random.default_rng(5)
    U, Y, u, h = rng.normal(size=(4, 6)), rng.normal(size=(4, _NOUT)), rng.normal(size=10), 1e-3
    row = np.full(len(names), np.nan)
    end = record_row(row, U, Y, u, h)
    col = {n: j for j, n in enumerate(names)}
    assert end == col["dof.omega_RR"] + 1 and np.all(np.isnan(row[end:]))     # the model's channels follow
    for i, w in enumerate(mech.wheel_names):
        assert row[col[f"{w}.x"]] == U[i, 0] + h * U[i, 2]                    # positions at the step end
        assert row[col[f"{w}.z"]] == U[i, 1] + h * U[i, 4]
        for j, v in enumerate(("vx", "vy", "vz", "omega")):
            assert row[col[f"{w}.{v}"]] == U[i, 2 + j]
        for j, o in enumerate(CHANNELS):
            assert row[col[f"{w}.{o}"]] == Y[i, j]
    for j, d in enumerate(mech.dof_names):
        assert row[col[f"dof.{d}"]] == u[j]


def test_coupler_factor_of_a_singular_matrix_names_the_field():
    from solver.cosim.base import Mechanics
    from solver.errors import KimaValueError

    class Null(Mechanics):
        wheel_names, dof_names = ("w",), ("a",)
        M = np.zeros((1, 1))

    with pytest.raises(KimaValueError, match="mass_matrix"):
        Coupler(Null(), 1e-3, np.zeros((1, 4, 4))).factor(np.zeros((1, 4, 1)))


def _excavator_closed_form(mech, tp, J, h, nsteps):
    """The linearly implicit Gauss-Seidel update of the excavator on linear tires, derived anew.

    No drive torque and no steer: Q_ext is gravity and the planar Coriolis terms; wheel i (hub
    at a_i ahead, b_i left of the CG, d below it) moves with vx = u_x - b_i r_z - d q_pitch,
    vy = u_y + a_i r_z + d q_roll, vz = u_z - a_i q_pitch + b_i q_roll, omega_i.  The linear tire
    answers from its inputs at the step start (LinearTire docstring).  Returns per step the new
    (q, u) and the tire forces (nsteps, 4, 4) as (Fx, Fy, Fz, My).
    """
    p = mech.p
    a, b, d = mech.a, mech.b, p.cg_height - p.r
    G = np.zeros((4, 4, 10))
    for i in range(4):
        G[i, 0, [0, 2, 4]] = 1.0, -b[i], -d
        G[i, 1, [1, 2, 5]] = 1.0, a[i], d
        G[i, 2, [3, 4, 5]] = 1.0, -a[i], b[i]
        G[i, 3, 6 + i] = 1.0
    m = p.mass
    M = np.diag([m, m, p.Izz, m, p.Iyy, p.Ixx] + [p.wheel_Iy] * 4)
    A = M - h * sum(G[i].T @ J[i] @ G[i] for i in range(4))
    q, u = np.zeros(6), np.zeros(10)
    q[3] = p.cg_height
    out_q, out_u, out_w = [], [], []
    for _ in range(nsteps):
        w = np.zeros((4, 4))
        for i in range(4):
            v = G[i] @ u
            z = q[3] - d - a[i] * q[4] + b[i] * q[5]
            pen = tp.r - (z + h * v[2])
            fz = max(0.0, tp.k * pen - tp.c * v[2]) if pen > 0.0 else 0.0
            if fz > 0.0:
                fx = tp.c_long * (tp.r * v[3] - v[0])
                w[i] = fx, -tp.c_lat * v[1], fz, -tp.r * fx
        c, s = math.cos(q[2]), math.sin(q[2])
        q = q + h * np.array([u[0] * c - u[1] * s, u[0] * s + u[1] * c, u[2], u[3], u[4], u[5]])
        Q = np.zeros(10)
        Q[0], Q[1], Q[3] = m * u[2] * u[1], -m * u[2] * u[0], -m * G_ACC
        Q += sum(G[i].T @ w[i] for i in range(4))
        u = u + np.linalg.solve(A, h * Q)
        out_q.append(q)
        out_u.append(u)
        out_w.append(w)
    return np.array(out_q), np.array(out_u), np.array(out_w)


def test_generic_and_compiled_masters_are_the_closed_form_update():
    # the excavator drops onto four linear tires (with pitch from its CG ahead of the mid-wheelbase
    # and a front/rear asymmetry of the Jacobian coupling surge and pitch): both masters against the
    # update derived anew, and against each other
    par = ExcavatorParams(cg_to_front=1.0, wheelbase=2.6)
    tp = LinearTireParams(r=par.r, k=1.0e6, c=8.0e4, c_long=1.0e5, c_lat=1.0e5)
    diag = (-1e5, -1e5, -8e4, -3e4)
    h, t_end = 1e-3, 0.6
    J = np.repeat(np.diag(diag)[None], 4, axis=0)
    ref_q, ref_u, ref_w = _excavator_closed_form(Excavator(par, drive_torque=0.0), tp, J, h, int(round(t_end / h)))
    assert np.ptp(ref_q[:, 4]) > 1e-3 and np.max(np.abs(ref_u[:, 0])) > 1e-6   # pitch and surge move
    runs = {}
    for compiled in (False, True):
        mech = Excavator(par, drive_torque=0.0)
        cfg = MasterConfig(macro_step=h, jacobian="fixed", fixed_jacobian=diag, compiled=compiled)
        res = runs[compiled] = run(mech, [LinearTire(tp) for _ in range(4)], t_end, cfg)
        assert res.meta["compiled"] is compiled
        for j, nm in enumerate(("X", "Y", "psi", "Z", "pitch", "roll")):
            scale = max(np.max(np.abs(ref_q[:, j])), 1e-3)
            assert np.max(np.abs(res[nm] - ref_q[:, j])) <= 1e-12 * scale, (compiled, nm)
        for j, nm in enumerate(mech.dof_names):
            scale = max(np.max(np.abs(ref_u[:, j])), 1e-3)
            assert np.max(np.abs(res[f"dof.{nm}"] - ref_u[:, j])) <= 1e-11 * scale, (compiled, nm)
        for i, w in enumerate(mech.wheel_names):
            for j, o in enumerate(("Fx", "Fy", "Fz", "My")):
                assert np.max(np.abs(res[f"{w}.{o}"] - ref_w[:, i, j])) <= 1e-9 * par.mass * G_ACC, (compiled, w, o)
    generic, fast = runs[False], runs[True]
    assert generic.columns() == fast.columns()
    for k in generic.columns():
        scale = max(float(np.max(np.abs(generic[k]))), 1e-6)
        assert np.max(np.abs(generic[k] - fast[k])) <= 1e-12 * scale, k


def test_the_update_is_defined_once_and_the_compiled_advance_calls_it():
    # one implementation: the coupling kernels are defined in solver/cosim/coupling.py only, and the
    # compiled excavator advance calls each of them (it has no linear solve of its own)
    import ast
    from pathlib import Path

    import solver
    import solver.cosim.fast as fast

    kernels = {"add_tire_forces", "implicit_matrix", "lu_factor", "velocity_increment", "record_row", "solve_small"}
    root = Path(solver.__file__).parent
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        defined = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)} & kernels
        assert not defined or path.name == "coupling.py", (path, defined)
    tree = ast.parse(Path(fast.__file__).read_text())
    adv = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "excavator_advance")
    called = {n.func.id for n in ast.walk(adv) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert kernels - {"solve_small"} <= called
    assert fast.add_tire_forces is add_tire_forces and fast.velocity_increment is velocity_increment
