"""The engine's MDPC kernel against the earlier implementation kept as a reference path.

``solver.fe._mdpc_reference`` is the return mapping as it was before the speed work (Illinois
iterations on the array-based surface functions).  The kernel in ``solver.fe.material`` must give
the same branch, stress, hardening variable and dissipation on random trial states that cover
every branch of every flow rule, including increments whose bracket crosses breakpoints of the
hardening curve and cap positions outside the tabulated range.  Both solve the same equations to
the same residual tolerance ``|F| <= 1e-11 (d + |p| (1 + tan b) + t + 1)``, so they agree to that
tolerance (the fast kernel stops at a different iterate inside the tolerance band).
"""

import math

import numpy as np
import pytest

from solver.fe import _mdpc_reference as ref
from solver.fe import material as mat
from solver.fe.soilfile import FESoil

SOILS = {
    "chapter5/abaqus": FESoil.chapter5(),
    "test_field/abaqus": FESoil.test_field().replace(flow="abaqus"),
    "test_field/associated": FESoil.test_field().replace(flow="associated"),
    "test_field/dilatancy": FESoil.test_field(),
}


def _random_cases(m, n, seed):
    """(stress (n, 6), state (n, NSTATE), strain increment (n, 6)) spread over the branches."""
    pr = m.props
    rng = np.random.default_rng(seed)
    nh = int(pr[14])
    es = pr[15:15 + nh]
    d, tb, tcut, kb = pr[6], pr[7], pr[12], pr[4]
    eps0 = pr[11]
    # cap position: inside the table, on its breakpoints, and beyond both ends
    eps = rng.uniform(es[0] - 0.2 * np.ptp(es), es[-1] + 0.2 * np.ptp(es), n)
    on_bp = rng.random(n) < 0.1
    eps[on_bp] = rng.choice(es, on_bp.sum())
    kap = eps - eps0
    pa = np.array([mat._cap_pa(pr, k) for k in kap])
    pb = np.array([mat._hard_pb(pr, e) for e in eps])
    # (p, t) around the composite surface: a quarter each over the whole range (tension zone to
    # beyond the cap), near the transition arc, in the tension zone, near the cap
    grp = np.arange(n) % 4
    p = rng.uniform(-1.3 * tcut, 1.3 * pb)
    arc = pr[9] * (d + pa * tb) * pr[67]                          # alpha (d + p_a tan b) sin b
    p = np.where(grp == 1, pa - rng.uniform(0.0, 2.0, n) * arc, p)
    p = np.where(grp == 2, -tcut * rng.uniform(0.9, 1.5, n), p)
    p = np.where(grp == 3, pa + rng.uniform(0.0, 1.2, n) * (pb - pa), p)
    c = mat._consts(pr)
    ttop = np.array([mat._t_top(c, x, y) if x < y else mat._cap_t(c, x, y) for x, y in zip(p, pa)])
    ttop = np.maximum(ttop, 0.05 * (d + pa * tb))
    t = ttop * np.where(grp == 0, rng.uniform(0.0, 1.4, n), rng.uniform(0.9, 1.1, n))
    t = np.where(grp == 2, rng.uniform(0.0, 1.5, n) * np.maximum(d - tcut * tb, 0.05 * d), t)
    # a random deviatoric direction of Mises norm t (K = 1 in these soils: t = q)
    dev = rng.normal(size=(n, 6))
    dev[:, :3] -= dev[:, :3].mean(axis=1, keepdims=True)
    qd = np.sqrt(1.5 * (np.sum(dev[:, :3] ** 2, 1) + 2 * np.sum(dev[:, 3:] ** 2, 1)))
    sig = dev * (t / qd)[:, None]
    sig[:, :3] -= p[:, None]
    # increments: explicit-like small ones and large ones (crossing breakpoints of the curve)
    size = 10.0 ** rng.uniform(-7, -2, n) * np.where(rng.random(n) < 0.2, 10.0, 1.0)
    de = rng.normal(size=(n, 6)) * size[:, None]
    de[:, :3] -= (rng.normal(size=n) * size * (kb > 0))[:, None] * 0.5
    st = np.zeros((n, mat.NSTATE))
    st[:, 1] = kap
    st[:, 0] = rng.uniform(0, 100, n)
    return sig, st, de


def _run(update, props, sig, st, de):
    s, z = sig.copy(), st.copy()
    F = np.eye(3)
    for i in range(len(s)):
        update(props, s[i], z[i], de[i], F, 1.0)
    return s, z


@pytest.mark.parametrize("name", sorted(SOILS))
def test_fast_kernel_equals_reference_on_random_states(name):
    m = SOILS[name].material()
    sig, st, de = _random_cases(m, 1500, seed=len(name))
    s_ref, z_ref = _run(ref.update_stress_ref, m.props, sig, st, de)
    s_new, z_new = _run(mat.update_stress, m.props, sig, st, de)
    br = z_ref[:, 2].astype(int)
    # every branch of the flow rule is exercised (the shipped soils have T = d / tan(beta): the
    # tension cut-off is the apex, branch "corner", which Abaqus' potential centred on the cap
    # never reaches; "tension" needs T < d / tan(beta): the next test)
    need = {0, 1, 2, 3} if name.endswith("abaqus") else {0, 1, 2, 3, 5}
    assert set(np.unique(br)) >= need, np.bincount(br, minlength=6)
    assert np.array_equal(br, z_new[:, 2].astype(int))
    scale = np.abs(sig).max(axis=1) + np.abs(s_ref).max(axis=1) + m.props[6] + 1.0
    err = np.abs(s_new - s_ref).max(axis=1) / scale
    assert err.max() < 1e-9, (err.max(), br[err.argmax()])
    # hardening variable (kappa = kappa_n + (p_tr - p) / K: compared on the stress scale), cap
    # position, deviatoric plastic strain, dissipation
    assert np.all(np.abs(z_new[:, 1] - z_ref[:, 1]) * m.props[4] <= 1e-9 * scale)
    assert np.allclose(z_new[:, 4], z_ref[:, 4], rtol=1e-8, atol=1e-6)
    # (q_tr - q) / 3G: a difference of two close numbers, compared on the stress scale
    assert np.all(np.abs(z_new[:, 3] - z_ref[:, 3]) * 3.0 * m.props[5] <= 1e-8 * scale)
    assert np.allclose(z_new[:, 0], z_ref[:, 0], rtol=1e-7, atol=1e-6)
    # elastic updates are the same bits (no iteration involved)
    el = br == 0
    assert np.array_equal(s_new[el], s_ref[el]) and np.array_equal(z_new[el], z_ref[el])


def test_fast_kernel_equals_reference_with_a_tension_cutoff():
    soil = FESoil.chapter5()
    base = soil.material().props
    m = mat.mdpc(E=base[2], nu=base[3], rho=base[1], cohesion=base[6], beta=math.atan(base[7]), R=base[8],
                 alpha=base[9], hardening_strain=soil.hardening_strain, hardening_pb=soil.hardening_yield_stress,
                 eps_vol0=base[11], tension_cutoff=0.3 * base[6] / base[7])
    sig, st, de = _random_cases(m, 1500, seed=7)
    s_ref, z_ref = _run(ref.update_stress_ref, m.props, sig, st, de)
    s_new, z_new = _run(mat.update_stress, m.props, sig, st, de)
    br = z_ref[:, 2].astype(int)
    assert {4, 5} <= set(np.unique(br))
    assert np.array_equal(br, z_new[:, 2].astype(int))
    scale = np.abs(sig).max(axis=1) + np.abs(s_ref).max(axis=1) + m.props[6] + 1.0
    assert (np.abs(s_new - s_ref).max(axis=1) / scale).max() < 1e-9


def test_breakpoint_crossing_return_lands_on_the_hardening_curve():
    """A hydrostatic compression increment that moves the cap across four breakpoints of the
    curve ends on p = p_b(eps_vol^pl) (the closed form of a hydrostatic cap return), in both."""
    m = SOILS["chapter5/abaqus"].material()
    pr = m.props
    sig0 = np.full(6, 0.0)
    sig0[:3] = -mat._hard_pb(pr, pr[11])
    st0 = mat.initial_state()
    de = np.array([-1, -1, -1, 0, 0, 0.0]) * 0.02
    for update in (ref.update_stress_ref, mat.update_stress):
        s, z = sig0.copy(), st0.copy()
        update(pr, s, z, de, np.eye(3), 1.0)
        eps = pr[11] + z[1]
        assert eps > pr[15 + 4]                                   # beyond the 5th point
        p = -s[:3].mean()
        assert p == pytest.approx(mat._hard_pb(pr, eps), rel=1e-9)
        assert p == pytest.approx(pr[4] * (0.06 - z[1]) - sig0[0], rel=1e-9)   # elastic part


@pytest.mark.parametrize("where", ["deps", "sig", "state"])
def test_nan_input_gives_nan_stress(where):
    """NaN anywhere in the input reaches the stress (the engine's non-finite check sees it)."""
    m = SOILS["test_field/dilatancy"].material()
    sig, st, de = _random_cases(m, 40, seed=3)
    {"deps": de, "sig": sig, "state": st}[where][:, 1] = np.nan
    s, _ = _run(mat.update_stress, m.props, sig, st, de)
    assert np.all(~np.isfinite(s).all(axis=1))
