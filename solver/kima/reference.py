"""Pure-numpy reference path of the KIMA contact (for tests and benchmarks).

Written independently of :mod:`solver.kima.kernels`: vectorised over the
quadrature points with numpy, scipy's ``brentq`` for the equilibria, and a
``dict`` for the rut memory.  Same equations, same conventions (SI).
"""

import math

import numpy as np
from scipy.optimize import brentq

from ..model import ModelConfig

__all__ = ["RefParams", "ref_contact", "ref_steady", "RefTireModel", "MECHANISMS"]

#: the soil mechanisms of the energy split (docs/model.md "Energy by mechanism"), then the carcass
MECHANISMS = ("compaction", "soil_elastic", "soil_damping", "reload_damping", "shear_slip",
              "carcass_damping", "carcass_spring", "carcass_rolling", "reload_loop")


class RefParams:
    """Plain-attribute parameter set built from ``Tire``, ``Soil`` and ``ModelConfig`` (SI)."""

    def __init__(self, tire, soil, config=None, mode=None, soil_damping=None):
        config = config or ModelConfig()
        self.r, self.b, self.Kt, self.Dt = tire.r, tire.b, tire.Kt, tire.Dt
        self.dmax = tire.r - tire.rim_radius
        self.k = soil.kc / tire.b + soil.kphi
        self.n, self.c, self.tphi = soil.n, soil.c, math.tan(soil.phi)
        self.Kx, self.Ky, self.cs, self.kr = soil.Kx, soil.Ky, soil.cs, soil.kr
        self.c1, self.c2, self.ku = soil.c1, soil.c2, soil.ku
        self.ch = soil.reload_damping
        self.rho = soil.reload_ratio
        self.p_inflation = tire.inflation_pressure + tire.carcass_pressure
        self.damping = config.soil_damping if soil_damping is None else bool(soil_damping)
        self.mode = config.mode if mode is None else mode
        self.exact_braking = config.braking == "exact"
        self.seed_moment = config.spin_moment == "seed"
        self.veps, self.hmax, self.dx = config.v_eps, config.h_max, config.memory_dx
        self.sigx, self.sigy = config.relaxation_length, config.relaxation_length_lateral
        self.gx, self.gw = np.polynomial.legendre.leggauss(config.n_quad)


def _za(mem, xi, dx):
    """Memory z_A [m] at ``xi``: linear interpolation between nodes j dx (dict j -> z_A)."""
    u = np.atleast_1d(np.asarray(xi, dtype=float)) / dx
    j = np.floor(u).astype(np.int64)
    f = u - j
    lo = np.array([mem.get(int(a), 0.0) for a in j])
    hi = np.array([mem.get(int(a) + 1, 0.0) for a in j])
    return (1.0 - f) * lo + f * hi


def _sigma(P, R, z, th, x0, sdir, mem):
    """Static radial stress [Pa] at angles ``th`` (eqs. 4.1 and 2.14).

    Also returns the mask of the points on the unloading/reloading line and the
    virgin stress there (the ceiling of the reload damping).
    """
    zw = z - R * (1.0 - np.cos(th))
    virgin = np.where(zw > 0.0, P.k * np.clip(zw, 0.0, None) ** P.n, 0.0)  # eq. (4.1)
    sig = virgin
    line = np.zeros(np.shape(th), dtype=bool)
    if mem:
        za = _za(mem, x0 + sdir * R * np.sin(th), P.dx)
        reload = np.clip(P.k * za ** P.n - P.ku * (za - zw), 0.0, None)  # eq. (2.14)
        line = (zw > 0.0) & (zw < za)
        sig = np.where(line, reload, sig)
    return sig, line, virgin


def _secant_sigma(P, R, z, th, x0, sdir, mem, datum):
    """Static stress [Pa] with the two-slope reload loop (docs/model.md "Soil hysteresis").

    Written from the law, not from the kernel: per point z_A and the reload datum z_f are
    interpolated between the memory nodes (a node without a datum is fully unloaded), z_f is
    kept within [z_A - (z_A - z_0)/rho, z_0] (z_0 = z_A - k z_A^n / k_u, eq. 2.14), and the
    stress is the secant from (z_f, 0) to (z_A, k z_A^n) below z_A, eq. (4.1) above.
    Returns (sigma, on-the-loop mask, virgin stress, elastic share of the secant's work).
    """
    zw = z - R * (1.0 - np.cos(th))
    virgin = np.where(zw > 0.0, P.k * np.clip(zw, 0.0, None) ** P.n, 0.0)  # eq. (4.1)
    u = np.atleast_1d(np.asarray(x0 + sdir * R * np.sin(th), dtype=float)) / P.dx
    j = np.floor(u).astype(np.int64)
    f = u - j

    def node(a):
        za = mem.get(int(a), 0.0)
        zf = datum.get(int(a), za - P.k * za ** P.n / P.ku / P.rho) if (datum is not None and za > 0.0) else \
            (za - P.k * za ** P.n / P.ku / P.rho if za > 0.0 else 0.0)
        return za, zf

    lo_n = np.array([node(a) for a in j]).reshape(-1, 2)
    hi_n = np.array([node(a + 1) for a in j]).reshape(-1, 2)
    za = (1.0 - f) * lo_n[:, 0] + f * hi_n[:, 0]
    zf = (1.0 - f) * lo_n[:, 1] + f * hi_n[:, 1]
    sa = P.k * np.clip(za, 0.0, None) ** P.n
    z0 = za - sa / P.ku                        # eq. (2.14) at zero stress
    zf = np.clip(zf, za - (za - z0) / P.rho, z0)
    line = (zw > 0.0) & (zw < za) & (za > 0.0)
    span = np.where(line, za - zf, 1.0)
    sec = np.where(line, sa / span, P.ku)      # secant modulus
    sig = np.where(line, np.clip(sec * (zw - zf), 0.0, None), virgin)
    return sig, line & (sig > 0.0), virgin, np.where(line, sec / P.ku, 1.0)


def _reload_damping(P, sig, line, virgin, vn):
    """Hunt-Crossley damping on the eq. (2.14) line (docs/model.md "Soil hysteresis").

    Points on the line take sigma (1 + c_h v_n), reloading at most up to the
    virgin curve; virgin points that unload (v_n < 0) take it too.
    """
    loop = sig * (1.0 + P.ch * vn)
    ceiling = np.maximum(virgin, sig)  # reloading rises at most to the virgin curve
    loop = np.where(vn > 0.0, np.minimum(loop, ceiling), np.maximum(loop, 0.0))
    return np.where((line | (vn < 0.0)) & (sig > 0.0), loop, sig)


def ref_contact(P, z, delta=0.0, slip=0.0, tan_a=0.0, v=1.0, vdown=0.0, sv=1.0, x0=0.0,
                sdir=1.0, mem=None, bristle=False, motion=None, datum=None):
    """Contact forces (dict, SI) at soil sinkage ``z`` [m] and deflection ``delta`` [m].

    ``bristle``: the transient-slip contact of the dynamic step (no ``sv`` on the
    shear stress; below v_eps the shear displacement blends to the standing
    wheel's uniform one, slip sigma_x and tan_a sigma_y).
    ``motion`` = (v_t, w_t, v_y): the wheel-centre speed along the travel direction
    sdir v_x [m/s], the spin rate sdir omega [rad/s] and v_y [m/s]; with it the result
    has ``power``, the work rate [W] of each soil mechanism (``vdown`` the sinkage rate),
    formed point by point from the surface velocities (docs/model.md "Energy by mechanism").
    ``datum``: the reload datum z_f [m] per memory node (dict) of the two-slope reload loop
    (``P.rho`` < 1; missing nodes are fully unloaded).
    """
    res = dict(Fx=0.0, Fy=0.0, Fz=0.0, My=0.0, Mz=0.0, Rc=0.0, sinkage=0.0, deflection=delta,
               contact_length=0.0, R=P.r, theta1=0.0, theta2=0.0, clamped=False,
               power=dict.fromkeys(MECHANISMS[:5] + ("carcass_rolling", "reload_loop", "traction"), 0.0))
    if z <= 0.0:
        return res
    R = P.r
    if delta > 0.0:
        ratio = delta / max(z, 1e-12)
        R = P.r * (math.sqrt(1.0 + ratio) + math.sqrt(ratio)) ** 2  # eq. (4.18)
    if z >= R:
        z = R
        res["clamped"] = True
    th1 = math.acos(1.0 - z / R)
    kr = P.kr + (1.0 - P.kr) * (1.0 - sv)
    th2 = -math.acos(1.0 - kr * z / R)
    thm = min(sv * th1 * (P.c1 + P.c2 * slip), th1)
    thm = max(thm, th2 + 1e-9 * (th1 - th2))
    lcon = R * (math.sin(th1) - math.sin(th2))
    kf = 1.0 / max(1.0 + slip, 1e-6) if (slip < 0.0 and P.exact_braking) else 1.0 - slip
    tot = dict(fx=0.0, fy=0.0, fz=0.0, my=0.0, mz=0.0, rc=0.0)
    pw = dict.fromkeys(res["power"], 0.0)
    e = R - (P.r - delta) if (delta > 0.0 and not P.seed_moment) else 0.0
    for lo, hi, front in ((thm, th1, True), (th2, thm, False)):
        half = 0.5 * (hi - lo)
        if half <= 0.0:
            continue
        th = 0.5 * (hi + lo) + half * P.gx
        w = P.gw * half
        thf = th if front else th1 - (th1 - thm) * (th - th2) / (thm - th2)  # eq. (2.24)
        fsec = np.ones(np.shape(thf))
        if P.rho < 1.0 and mem:
            sig, line, virgin, fsec = _secant_sigma(P, R, z, thf, x0, sdir, mem, datum)
        else:
            sig, line, virgin = _sigma(P, R, z, thf, x0, sdir, mem)
        on = sig > 0.0
        s_static = np.where(on, sig, 0.0)
        if P.ch > 0.0 and mem is not None:  # the dynamic contact (rut memory)
            sig = _reload_damping(P, sig, line, virgin, vdown * np.cos(thf))
        s_ch = np.where(on, sig, 0.0) - s_static
        s_cs = np.zeros_like(s_static)
        if P.damping and lcon > 0.0:
            vr = np.clip(v * np.sin(th) + vdown * np.cos(th), 0.0, None)
            s_cs = np.where(on, P.cs * vr / (P.b * lcon), 0.0)  # eq. (4.3)
            sig = sig + s_cs
        jx = R * ((th1 - th) - kf * (math.sin(th1) - np.sin(th)))  # eq. (4.7)
        jy = R * kf * (th1 - th) * tan_a  # eq. (4.8)
        if bristle:  # rolling part weighted by sv, standing part (uniform) by 1 - sv
            jx = sv * jx + (1.0 - sv) * P.sigx * slip
            jy = sv * jy + (1.0 - sv) * P.sigy * tan_a
        jxn, jyn = jx / P.Kx, jy / P.Ky
        je = np.hypot(jxn, jyn)
        mag = (1.0 if bristle else sv) * (P.c + sig * P.tphi) * (1.0 - np.exp(-je))
        safe = np.where(je > 0.0, je, 1.0)
        tx = np.where(on & (je > 0.0), mag * jxn / safe, 0.0)
        ty = np.where(on & (je > 0.0), mag * jyn / safe, 0.0)
        sig = np.where(on, sig, 0.0)
        tot["fx"] += np.sum(w * (tx * np.cos(th) - sig * np.sin(th)))
        tot["fz"] += np.sum(w * (tx * np.sin(th) + sig * np.cos(th)))
        tot["fy"] += np.sum(w * ty)
        tot["mz"] += np.sum(w * ty * np.sin(th))
        # moment about the wheel centre (e below the substitute centre): r x f
        tot["my"] += np.sum(w * (tx * (R - e * np.cos(th)) + e * sig * np.sin(th)))
        tot["rc"] += np.sum(w * sig * np.sin(th))
        if motion is not None:  # work rates from the surface velocities, point by point
            vt, wt, vy = motion
            vn = vt * np.sin(th) + vdown * np.cos(th)                # into the soil
            vs = wt * P.r - vt * np.cos(th) + vdown * np.sin(th)     # tread over ground (eq. 4.7)
            # the spin moment's levers about the wheel centre against the tread speed w_t r
            pw["carcass_rolling"] += np.sum(w * wt * (tx * (R - e * np.cos(th) - P.r) + e * sig * np.sin(th)))
            zw = z - R * (1.0 - np.cos(thf))
            fel = np.where(line, 1.0, np.minimum(P.n * s_static / (np.maximum(zw, 1e-300) * P.ku), 1.0))
            pw["reload_loop"] += np.sum(w * np.where(line, 1.0 - fsec, 0.0) * s_static * vn)
            fel = np.where(line, fsec, fel)
            pw["soil_elastic"] += np.sum(w * fel * s_static * vn)
            pw["compaction"] += np.sum(w * (1.0 - fel) * s_static * vn)
            pw["reload_damping"] += np.sum(w * s_ch * vn)
            pw["soil_damping"] += np.sum(w * s_cs * vn)
            pw["shear_slip"] += np.sum(w * (tx * vs + ty * vy))
            pw["traction"] += np.sum(w * tx * vt * np.cos(th))
    bR = P.b * R
    res.update(Fx=sdir * bR * tot["fx"], Fz=bR * tot["fz"], Fy=-bR * tot["fy"],
               Mz=-sdir * bR * R * tot["mz"], My=-sdir * bR * tot["my"], Rc=bR * tot["rc"],
               sinkage=z, contact_length=lcon, R=R, theta1=th1, theta2=th2,
               power={k: bR * val for k, val in pw.items()})
    return res


def ref_steady(P, load, slip=0.0, slip_angle=0.0, speed=1.0):
    """Steady rolling at wheel load ``load`` [N] (numpy/scipy reference of ``kernels.steady``)."""
    mode = P.mode
    if mode == "auto":
        k, n, b = P.k, P.n, P.b
        pg = k ** (1 / (2 * n + 1)) * (3 * load / ((3 - n) * b * math.sqrt(2 * P.r))) ** (2 * n / (2 * n + 1))
        mode = "rigid" if P.p_inflation >= pg else "deformable"
    delta = min(load / P.Kt, P.dmax) if mode == "deformable" else 0.0
    tan_a = math.tan(slip_angle)
    sv = min(1.0, abs(speed) / P.veps)

    def g(z):
        return ref_contact(P, z, delta, slip, tan_a, abs(speed), 0.0, sv)["Fz"] - load

    hi = 1e-3
    while g(hi) < 0.0 and hi < 0.999 * P.r:
        hi = min(2 * hi, 0.999 * P.r)
    z = brentq(g, 1e-12, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    return ref_contact(P, z, delta, slip, tan_a, abs(speed), 0.0, sv)


class RefTireModel:
    """Reference dynamic model (numpy/scipy): the same step as ``kernels.step``."""

    def __init__(self, tire, soil, config=None):
        self.P = RefParams(tire, soil, config)
        self.delta = 0.0
        self.mem = {}
        self.datum = {}     # reload datum z_f per node (two-slope reload loop, rho < 1)
        self.q = 0.0        # longitudinal transient slip, wheel frame
        self.beta = 0.0     # lateral transient state tan(alpha)
        self.g = 0.0        # rolling shape of the contact: sign = entry side, |g| = rolling factor
        self.transient = self.P.sigx > 0.0 or self.P.sigy > 0.0
        self.energy = dict.fromkeys(MECHANISMS + ("traction",), 0.0)   # [J] since construction

    def _relax(self, vx, vy, omega, hs, slip_i, tan_i, sdir):
        """Backward-Euler update of the transient slip states; slip and tan(alpha) for the forces."""
        from .kernels import TRANSIENT_SAT, TRANSIENT_TAU, TRANSIENT_V_LOW

        P = self.P

        def fade(speed):
            return 0.5 + 0.5 * math.cos(math.pi * speed / TRANSIENT_V_LOW) if speed < TRANSIENT_V_LOW else 0.0

        sig_g = P.sigx if P.sigx > 0.0 else P.sigy
        goal = float(np.sign(vx)) if vx != 0.0 else self.g       # the contact shape follows the travel
        self.g += float(np.clip(goal - self.g, -abs(vx) * hs / sig_g, abs(vx) * hs / sig_g))
        side = float(np.sign(self.g)) if self.g != 0.0 else sdir
        slip = slip_i if side == sdir else -slip_i
        sdir = side
        tan_a = tan_i
        tmax = math.tan(math.radians(89.0))
        if P.sigx > 0.0:
            du = omega * P.r - vx                           # slip velocity [m/s]
            vref = max(abs(vx), abs(omega * P.r))
            q = (P.sigx * self.q + hs * du) / (P.sigx + hs * vref)
            bound = min(1.0, max(TRANSIENT_SAT * P.Kx / P.sigx, abs(slip_i)))
            self.q = float(np.clip(q, -bound, bound))
            slip = float(np.clip(sdir * self.q + sdir * fade(vref) * TRANSIENT_TAU * du / P.sigx, -1.0, 1.0))
        if P.sigy > 0.0:
            b = (P.sigy * self.beta + hs * vy) / (P.sigy + hs * abs(vx))
            bound = min(tmax, max(TRANSIENT_SAT * P.Ky / P.sigy, abs(tan_i)))
            self.beta = float(np.clip(b, -bound, bound))
            tan_a = float(np.clip(self.beta + fade(abs(vx)) * TRANSIENT_TAU * vy / P.sigy, -tmax, tmax))
        return slip, tan_a, abs(self.g), side

    def _kin(self, vx, vy, omega):
        sdir = -1.0 if (vx < 0.0 or (vx == 0.0 and omega < 0.0)) else 1.0
        v, w = abs(vx), sdir * omega * self.P.r
        sv = min(1.0, max(v, abs(w), abs(vy)) / self.P.veps)
        if w >= v and w > 0.0:
            slip = 1.0 - v / w
        elif v > 0.0:
            slip = w / v - 1.0
        else:
            slip = 0.0
        slip = min(max(slip, -1.0), 1.0)
        tan_a = float(np.clip(vy / max(v, self.P.veps), -math.tan(math.radians(89)), math.tan(math.radians(89))))
        return slip, tan_a, sv, sdir

    def _update_loop(self, res, xs, sdir):
        """Memory of the two-slope reload loop: z_A and the datum z_f of the nodes under the wheel."""
        P = self.P
        zs, R = res["sinkage"], res["R"]
        inside = set()
        if zs > 0.0:
            xa, xb = xs + sdir * R * math.sin(res["theta2"]), xs + sdir * R * math.sin(res["theta1"])
            for node in range(math.ceil(min(xa, xb) / P.dx), math.floor(max(xa, xb) / P.dx) + 1):
                th = math.asin(min(max(sdir * (node * P.dx - xs) / R, -1.0), 1.0))
                zw = zs - R * (1.0 - math.cos(th))
                if zw > 0.0:
                    inside.add(node)
                    if zw >= self.mem.get(node, 0.0):          # virgin loading
                        self.mem[node] = zw
                        self.datum[node] = zw - P.k * zw ** P.n / P.ku
                    elif zw < self.datum[node]:               # the datum follows the wheel up
                        za = self.mem[node]
                        self.datum[node] = max(zw, za - P.k * za ** P.n / P.ku / P.rho)
        rw = max(R if zs > 0.0 else 0.0, P.r)
        for node in range(math.ceil((xs - rw) / P.dx), math.floor((xs + rw) / P.dx) + 1):
            if node in self.mem and node not in inside:     # out of contact: fully unloaded
                za = self.mem[node]
                self.datum[node] = za - P.k * za ** P.n / P.ku / P.rho

    def step(self, x, z, vx, vy, vz, omega, h):
        """Advance by ``h`` [s]; returns the contact dict at the end of the step."""
        P = self.P
        nsub = max(1, math.ceil(h / P.hmax - 1e-9))
        hs = h / nsub
        slip_i, tan_i, sv, sdir_i = self._kin(vx, vy, omega)
        slip, tan_a, sdir = slip_i, tan_i, sdir_i
        tr = self.transient
        v, ddot = abs(vx), -vz
        res = None
        for ks in range(1, nsub + 1):
            xs = x + vx * ks * hs
            d = P.r - (z + vz * ks * hs)
            dn = self.delta
            if tr:
                slip, tan_a, sv, sdir = self._relax(vx, vy, omega, hs, slip_i, tan_i, sdir_i)
            motion = (sdir * vx, sdir * omega, vy)
            if P.mode == "rigid":
                delta = 0.0
                res = ref_contact(P, d, 0.0, slip, tan_a, v, ddot, sv, xs, sdir, self.mem, tr, motion,
                                  self.datum)
            else:
                dfree = dn * P.Dt / (P.Dt + P.Kt * hs)
                if d <= dfree:
                    delta = dfree
                else:
                    def g(dl, slip=slip, tan_a=tan_a, sv=sv, sdir=sdir):
                        rate = (dl - dn) / hs
                        fz = ref_contact(P, d - dl, dl, slip, tan_a, v, ddot - rate, sv, xs, sdir, self.mem,
                                         tr, None, self.datum)["Fz"]
                        return P.Kt * dl + P.Dt * rate - max(fz, 0.0)
                    hi = min(d, P.dmax)
                    if g(hi) <= 0.0:
                        delta = hi
                    elif g(dfree) >= 0.0:
                        delta = dfree
                    else:
                        delta = brentq(g, dfree, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
                res = ref_contact(P, d - delta, delta, slip, tan_a, v, ddot - (delta - dn) / hs, sv, xs,
                                  sdir, self.mem, tr, motion, self.datum)
                self.energy["carcass_spring"] += P.Kt * delta * (delta - dn)       # eq. (4.17)
                self.energy["carcass_damping"] += P.Dt * (delta - dn) ** 2 / hs
            for key, val in res["power"].items():
                self.energy[key] += val * hs
            self.delta = delta
            if P.rho < 1.0:
                self._update_loop(res, xs, sdir)
            elif res["sinkage"] > 0.0:
                R, zs = res["R"], res["sinkage"]
                xa, xb = xs + sdir * R * math.sin(res["theta2"]), xs + sdir * R * math.sin(res["theta1"])
                for node in range(math.ceil(min(xa, xb) / P.dx), math.floor(max(xa, xb) / P.dx) + 1):
                    th = math.asin(min(max(sdir * (node * P.dx - xs) / R, -1.0), 1.0))
                    zw = zs - R * (1.0 - math.cos(th))
                    if zw > 0.0:
                        self.mem[node] = max(self.mem.get(node, 0.0), zw)
        res = dict(res, deflection=self.delta, slip=slip, slip_angle=math.atan(tan_a),
                   energy=dict(self.energy))
        return res
