"""Rigid bodies and penalty contact with Coulomb friction for the explicit FE engine.

Soil surface nodes (the *slave* nodes) are pushed out of rigid bodies (the *masters*) by
a penalty spring along the body's outward normal; the tangential force is an elastic
spring that is returned to the Coulomb cone ``|f_t| <= mu f_n`` (regularised stick/slip).
The seed's FE models use Coulomb friction with mu = 0.6 between tread and soil and a
penalty "sticking stiffness" inside the sticking region (seed section 5.3); that is what
this module does for rigid bodies. All quantities SI (m, s, N, N m, J, rad).

Layering (as the KIMA kernels): scalar kernels (:func:`penetration`, :func:`node_force`)
-> array kernel (:func:`contact_array`, ``prange`` over slave nodes) -> the small Python
API (:class:`RigidBody`, :class:`RigidContact`).

Bodies
------
A body is a shape (:class:`Plate`, :class:`BoxFrame`, :class:`Wheel`) at a pose: the
reference point ``c`` (world, m) and the rotation matrix ``R`` (body -> world). The
velocity state is ``v`` (m/s) and ``w`` (rad/s), both in world axes. Each of the six
degrees of freedom ``(x, y, z, rx, ry, rz)`` is either imposed (a velocity function of
time, or a displacement law) or force controlled (mass or moment of inertia about the
world axis, plus an applied load). The provider advances the bodies inside
:meth:`RigidContact.apply` with the engine's central differences: each call first carries
every body to the call's time ``t`` with the velocity of the interval just ended (an
imposed displacement law puts it exactly at ``d(t)``), evaluates the contact forces at
``t``, then sets the velocity of the next interval (free degrees of freedom:
``v += dt (F_contact + F_applied) / m``). Body and soil therefore always share one time.

Shapes (body frame; the soil is met by the body's outward normal):

- ``Plate(length, width, thickness)``: the rectangle ``|xi| <= length/2``,
  ``|eta| <= width/2`` with its contact face at ``zeta = 0`` and the body above it
  (``0 < zeta < thickness``); nodes inside are pushed along ``-zeta`` (down).
- ``BoxFrame(length, width, height, wall)``: an open rectangular frame (no top or
  bottom): inner opening ``length x width``, walls ``wall`` thick, from ``zeta = 0`` to
  ``height``; nodes that enter a wall are pushed back into the opening (a node in a corner
  block feels both walls).
- ``Wheel(radius, width, lugs, lug_height, lug_width, lug_angle)``: a cylinder about the
  body's ``eta`` axis (the spin axis) with optional straight tread lugs (bars of
  ``lug_height x lug_width`` on the tread, ``lug_angle`` between the bar and the axle, so
  0 is a bar across the tread). A node inside the body leaves through the nearest face
  (tread, side face, lug top or lug flank).

Penalty stiffness
-----------------
Per slave node ``k_n = penalty_factor * M * A / h`` [N/m]: ``M`` the P-wave modulus of the
soil (``K + 4G/3``), ``A`` the node's share of the contacting element faces and ``h`` the
element size normal to them (volume / face area). ``M A / h`` is the stiffness of the
element layer under the node; the default factor 1 makes the contact spring as stiff as
that layer. (A factor 0.1, LS-DYNA's default scale, let a plate on the elastic chapter-5
soil intrude by about half its travel on a 20 mm mesh: the contact spring per unit area,
``f M / h``, must be stiff against the soil's own plate stiffness, about ``E / width``.)
The intrusion that remains is reported (``RigidBody.penetration``) so that a run can
subtract it from the body's travel. With ``m`` the node's lumped mass (``rho A h / 2``
for a surface node) the spring's frequency is ``k_n / m = 2 f c^2 / h^2``; central
differences stay stable while ``(omega_el^2 + k/m) dt^2 <= 4``, and since ``omega_el dt
<= 2 dt / dt_crit``, :meth:`RigidContact.check_stability` requires ``max(k_n, k_t) dt^2 /
m <= 4 (1 - (dt / dt_crit)^2)`` before a run. For cube elements (``dt_crit = h / (sqrt(3)
c)``) and the engine's safety factor 0.9 this allows ``f <= 1.4``. The tangential
stiffness is ``k_t = tangent_ratio * k_n``.
Optional normal contact damping ``c_n = 2 zeta sqrt(k_n m)`` (default off).

Energies (J, accumulated over the run): ``contact_work`` the work the bodies do on the
soil through the contact forces (the run's external work input), ``contact_friction`` the
frictional dissipation ``mu f_n |slip|``, ``contact_damping`` the dissipation of the
contact dampers, and ``contact_elastic`` the energy stored in the penalty springs now.
``contact_work`` = work received by the soil nodes + ``contact_friction`` +
``contact_damping`` + ``contact_elastic`` (to the time-discretisation error), which the
tests check.
"""

import math

import numpy as np
from numba import prange

from .._jit import njit, pjit
from ..errors import KimaValueError
from ..model import check_finite

__all__ = [
    "Plate", "BoxFrame", "Wheel", "Motion", "RigidBody", "RigidContact",
    "penetration", "node_force", "contact_array", "surface_faces", "node_penalty_stiffness",
    "KIND_PLATE", "KIND_FRAME", "KIND_WHEEL", "NG", "MU_TREAD_SOIL", "PENALTY_FACTOR",
    "SurfaceContact", "project_quad", "surface_search", "surface_contact_array", "check_penalty_floor",
]

#: Coulomb friction coefficient tread-soil (seed section 5.3).
MU_TREAD_SOIL = 0.6
#: Default penalty factor (multiple of the stiffness of the element layer under a node).
PENALTY_FACTOR = 1.0

KIND_PLATE, KIND_FRAME, KIND_WHEEL = 0, 1, 2
#: Height above a plate's face, as a fraction of its thickness, up to which a node always leaves
#: through the face (the edge rim, if larger, sets it): the side faces start there (Plate docstring).
SIDE_FACE_START = 0.02
#: Geometry record: ``geo[0]`` kind, ``geo[1:8]`` shape parameters (see the shape classes).
NG = 8

#: Faces of a VTK_HEXAHEDRON (local node numbers, outward order irrelevant here).
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6],
                      [3, 0, 4, 7]], dtype=np.int64)

# ---- scalar kernels ---------------------------------------------------------------------


@njit
def penetration(geo, xi, eta, zeta):
    """Penetration depth [m] of a point into a body, and the body's outward normal.

    Parameters
    ----------
    geo : ndarray (NG,)
        Geometry record of the body (``geo[0]`` kind code).
    xi, eta, zeta : float
        Point in the body frame [m].

    Returns
    -------
    tuple of 4 float
        Penetration depth ``d`` [m] (``d <= 0``: no contact) and the unit outward normal
        of the body at the exit point (body frame), the direction of the contact force on
        the soil node.
    """
    kind = int(geo[0])
    if kind == KIND_PLATE:
        a, b, t, rim = geo[1], geo[2], geo[3], geo[4]
        if zeta > 0.0 and zeta < t:
            # the body is the block |xi| < a + rim, |eta| < b + rim, 0 < zeta < t; a point in it
            # leaves through the nearest of the face (depth zeta, faded over the rim: Plate.rim),
            # the side faces at a + rim, b + rim and the top (Plate docstring)
            sx = a + rim - abs(xi)
            sy = b + rim - abs(eta)
            if sx >= 0.0 and sy >= 0.0:
                w = 1.0
                if rim > 0.0:        # edge fade: the weight falls linearly to 0 at the rim's end
                    w = (1.0 - max(abs(xi) - a, 0.0) / rim) * (1.0 - max(abs(eta) - b, 0.0) / rim)
                dz = zeta * w
                st = t - zeta
                if zeta <= max(rim, SIDE_FACE_START * t) or (dz <= sx and dz <= sy and dz <= st):
                    return dz, 0.0, 0.0, -1.0
                if st < sx and st < sy:
                    return st, 0.0, 0.0, 1.0
                if sx <= sy:
                    return sx, math.copysign(1.0, xi), 0.0, 0.0
                return sy, 0.0, math.copysign(1.0, eta), 0.0
        return 0.0, 0.0, 0.0, 0.0
    if kind == KIND_FRAME:
        a, b, h, t = geo[1], geo[2], geo[3], geo[4]
        if zeta < 0.0 or zeta > h:
            return 0.0, 0.0, 0.0, 0.0
        px = abs(xi) - a
        py = abs(eta) - b
        gx = 0.0
        gy = 0.0
        if px > 0.0 and px < t and abs(eta) < b + t:
            gx = -math.copysign(px, xi)
        if py > 0.0 and py < t and abs(xi) < a + t:
            gy = -math.copysign(py, eta)
        d = math.sqrt(gx * gx + gy * gy)
        if d > 0.0:
            return d, gx / d, gy / d, 0.0
        return 0.0, 0.0, 0.0, 0.0
    # wheel: cylinder about eta
    r, hb, nlug, hl, wl, alpha, phase = geo[1], geo[2], geo[3], geo[4], geo[5], geo[6], geo[7]
    if abs(eta) >= hb:
        return 0.0, 0.0, 0.0, 0.0
    rho = math.sqrt(xi * xi + zeta * zeta)
    dl = hb - abs(eta)               # exit through the side face
    if rho < r:
        dr = r - rho
        if dr <= dl and rho > 0.0:
            return dr, xi / rho, 0.0, zeta / rho
        return dl, 0.0, math.copysign(1.0, eta), 0.0
    if nlug < 0.5 or rho >= r + hl:
        return 0.0, 0.0, 0.0, 0.0
    pitch = 2.0 * math.pi / nlug
    th = math.atan2(zeta, xi) - phase - eta * math.tan(alpha) / r
    k = math.floor(th / pitch + 0.5)
    dperp = r * (th - k * pitch) * math.cos(alpha)    # signed distance from the lug centre line
    if abs(dperp) >= 0.5 * wl:
        return 0.0, 0.0, 0.0, 0.0
    dtop = r + hl - rho
    dside = 0.5 * wl - abs(dperp)
    if dtop <= dside and dtop <= dl:
        return dtop, xi / rho, 0.0, zeta / rho
    if dl <= dside:
        return dl, 0.0, math.copysign(1.0, eta), 0.0
    # flank normal: sign(dperp) (cos(alpha) e_theta - sin(alpha) e_eta), e_theta = (-zeta, 0, xi)/rho
    s = math.copysign(1.0, dperp)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return dside, -s * ca * zeta / rho, -s * sa, s * ca * xi / rho


@njit
def node_force(d, n, vrel, ft, k, mu, dt):
    """Penalty normal force and regularised Coulomb friction on one node.

    Parameters
    ----------
    d : float
        Penetration [m] (``<= 0``: no contact, the tangential spring is released).
    n : tuple of 3 float
        Unit normal (world), the direction of the normal force on the node.
    vrel : tuple of 3 float
        Node velocity minus the body's velocity at the node [m/s].
    ft : ndarray (3,)
        Tangential spring force [N] (state, updated in place).
    k : ndarray (3,)
        Normal and tangential penalty stiffness [N/m] and normal damping [N s/m].
    mu : float
        Coulomb friction coefficient [-].
    dt : float
        Time step [s].

    Returns
    -------
    tuple of 6 float
        Force on the node [N] (3), friction dissipation increment [J], damping
        dissipation increment [J], stored spring energy [J].
    """
    if d <= 0.0:
        ft[0] = 0.0
        ft[1] = 0.0
        ft[2] = 0.0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    kn, kt, cn = k[0], k[1], k[2]
    n0, n1, n2 = n
    v0, v1, v2 = vrel
    vn = v0 * n0 + v1 * n1 + v2 * n2
    fn = kn * d - cn * vn
    if fn < 0.0:
        fn = 0.0                     # no tension across the interface (seed 5.3 "hard" contact)
    # carry the old tangential force into the current tangent plane, keeping its magnitude
    fo = math.sqrt(ft[0] * ft[0] + ft[1] * ft[1] + ft[2] * ft[2])
    fdn = ft[0] * n0 + ft[1] * n1 + ft[2] * n2
    t0 = ft[0] - fdn * n0
    t1 = ft[1] - fdn * n1
    t2 = ft[2] - fdn * n2
    tn = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if tn > 0.0:
        s = fo / tn
        t0 *= s
        t1 *= s
        t2 *= s
    # elastic trial: the spring resists the tangential relative motion
    t0 -= kt * (v0 - vn * n0) * dt
    t1 -= kt * (v1 - vn * n1) * dt
    t2 -= kt * (v2 - vn * n2) * dt
    tt = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    fmax = mu * fn                   # Coulomb limit (seed section 5.3)
    dfric = 0.0
    if tt > fmax:
        slip = (tt - fmax) / kt      # slip of the return to the cone [m]
        s = fmax / tt
        t0 *= s
        t1 *= s
        t2 *= s
        dfric = fmax * slip
        tt = fmax
    ft[0] = t0
    ft[1] = t1
    ft[2] = t2
    ddamp = -(fn - kn * d) * vn * dt     # power of the (possibly cut) damper force
    return (fn * n0 + t0, fn * n1 + t1, fn * n2 + t2, dfric, ddamp,
            0.5 * kn * d * d + 0.5 * tt * tt / kt)


# ---- array kernels ----------------------------------------------------------------------


def _contact_loop(geo, pose, x, v, nodes, stiff, mu, dt, ft, fnode, energy):
    """Contact forces of one rigid body on a set of slave nodes (loop over the nodes).

    Parameters
    ----------
    geo : ndarray (NG,)
        Geometry record.
    pose : ndarray (18,)
        ``c (3)``, ``R (9, row-major, body -> world)``, ``v (3)``, ``w (3)`` [m, -, m/s, rad/s].
    x, v : ndarray (nn, 3)
        Current node positions [m] and velocities [m/s].
    nodes : ndarray (ns,) int64
        Slave node numbers.
    stiff : ndarray (ns, 3)
        Per slave node ``k_n``, ``k_t`` [N/m] and ``c_n`` [N s/m].
    mu : float
        Friction coefficient.
    dt : float
        Time step [s].
    ft : ndarray (ns, 3)
        Tangential spring forces (state, in place).
    fnode : ndarray (ns, 3)
        Output: contact force on each slave node [N].
    energy : ndarray (ns, 5)
        Output: friction and damping dissipation increments, stored spring energy [J],
        ``k_n d`` [N] and ``k_n`` [N/m] of the nodes in contact (0 elsewhere).
    """
    ns = nodes.shape[0]
    for j in prange(ns):
        i = nodes[j]
        r0 = x[i, 0] - pose[0]
        r1 = x[i, 1] - pose[1]
        r2 = x[i, 2] - pose[2]
        # body-frame coordinates: R^T r
        xi = pose[3] * r0 + pose[6] * r1 + pose[9] * r2
        eta = pose[4] * r0 + pose[7] * r1 + pose[10] * r2
        zeta = pose[5] * r0 + pose[8] * r1 + pose[11] * r2
        d, l0, l1, l2 = penetration(geo, xi, eta, zeta)
        n = (pose[3] * l0 + pose[4] * l1 + pose[5] * l2,
             pose[6] * l0 + pose[7] * l1 + pose[8] * l2,
             pose[9] * l0 + pose[10] * l1 + pose[11] * l2)
        # node velocity minus the body velocity at the node, v_b + w x r
        vr = (v[i, 0] - (pose[12] + pose[16] * r2 - pose[17] * r1),
              v[i, 1] - (pose[13] + pose[17] * r0 - pose[15] * r2),
              v[i, 2] - (pose[14] + pose[15] * r1 - pose[16] * r0))
        f0, f1, f2, e0, e1, e2 = node_force(d, n, vr, ft[j], stiff[j], mu, dt)
        fnode[j, 0] = f0
        fnode[j, 1] = f1
        fnode[j, 2] = f2
        energy[j, 0] = e0
        energy[j, 1] = e1
        energy[j, 2] = e2
        if d > 0.0:
            energy[j, 3] = stiff[j, 0] * d
            energy[j, 4] = stiff[j, 0]
        else:
            energy[j, 3] = 0.0
            energy[j, 4] = 0.0


#: Parallel array kernel (``prange`` over the slave nodes).
contact_array = pjit(_contact_loop)
#: The same loop compiled serially: for small slave sets a thread launch costs more than it saves.
contact_array_serial = njit(_contact_loop)
#: Slave sets smaller than this use :data:`contact_array_serial`.
PARALLEL_MIN_NODES = 20000


@njit
def _scatter(nodes, fnode, energy, x, c, f, res):
    """Add node forces into ``f``; ``res``: force (0:3) and moment about ``c`` (3:6) on the
    body, the sums of the friction, damping and stored energies (6:9) [N, N m, J] and of
    ``k_n d`` and ``k_n`` over the nodes in contact (9, 10)."""
    for k in range(11):
        res[k] = 0.0
    for j in range(nodes.shape[0]):
        res[6] += energy[j, 0]
        res[7] += energy[j, 1]
        res[8] += energy[j, 2]
        res[9] += energy[j, 3]
        res[10] += energy[j, 4]
        i = nodes[j]
        f0, f1, f2 = fnode[j, 0], fnode[j, 1], fnode[j, 2]
        if f0 == 0.0 and f1 == 0.0 and f2 == 0.0:
            continue
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2
        r0 = x[i, 0] - c[0]
        r1 = x[i, 1] - c[1]
        r2 = x[i, 2] - c[2]
        res[0] -= f0
        res[1] -= f1
        res[2] -= f2
        res[3] -= r1 * f2 - r2 * f1
        res[4] -= r2 * f0 - r0 * f2
        res[5] -= r0 * f1 - r1 * f0


# ---- mesh helpers -------------------------------------------------------------------------


def surface_faces(conn, nodes):
    """Hexahedron faces whose four nodes all lie in ``nodes``.

    Parameters
    ----------
    conn : ndarray (ne, 8) int64
        Element connectivity (VTK_HEXAHEDRON order).
    nodes : array_like of int
        Node set (e.g. the soil surface ``zmax``).

    Returns
    -------
    faces : ndarray (nf, 4) int64
        Node numbers of each face.
    elems : ndarray (nf,) int64
        Element of each face.
    """
    conn = np.asarray(conn, dtype=np.int64)
    mask = np.zeros(int(conn.max()) + 1, dtype=bool)
    nodes = np.asarray(nodes, dtype=np.int64)
    mask[nodes[nodes < mask.size]] = True
    fn = conn[:, HEX_FACES]                      # (ne, 6, 4)
    inside = mask[fn].all(axis=2)
    e, k = np.nonzero(inside)
    return fn[e, k], e.astype(np.int64)


def _quad_area(P):
    """Areas of quads ``P (nf, 4, 3)`` (half the cross product of the diagonals) [m^2]."""
    return 0.5 * np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1)


def _hex_volume(X, conn):
    """Volumes of hexahedra from the centre Jacobian (exact for parallelepipeds) [m^3]."""
    P = X[conn]                                   # (ne, 8, 3)
    sx = np.array([-1, 1, 1, -1, -1, 1, 1, -1], float)
    sy = np.array([-1, -1, 1, 1, -1, -1, 1, 1], float)
    sz = np.array([-1, -1, -1, -1, 1, 1, 1, 1], float)
    J = np.stack([np.einsum("k,ekd->ed", s, P) / 8.0 for s in (sx, sy, sz)], axis=1)
    return 8.0 * np.abs(np.linalg.det(J))


def node_penalty_stiffness(X, conn, nodes, wave_modulus, factor=PENALTY_FACTOR):
    """Penalty stiffness of each slave node, ``factor * M * A / h`` [N/m].

    Parameters
    ----------
    X : ndarray (nn, 3)
        Node coordinates [m].
    conn : ndarray (ne, 8) int64
        Connectivity.
    nodes : ndarray (ns,) int64
        Slave nodes.
    wave_modulus : float or ndarray (ne,)
        P-wave modulus ``M = K + 4 G / 3`` of the elements [Pa].
    factor : float
        Penalty factor (fraction of the element-layer stiffness ``M A / h``).

    Returns
    -------
    ndarray (ns,)
        ``k_n`` [N/m]; 0 for a slave node on no element face of the set.

    Examples
    --------
    One unit cube, M = 1 Pa, its top face as the slave set: each top node gets a quarter
    of M A / h = 1 N/m times the factor.

    >>> X = np.array([[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0,0,1],[1,0,1],[1,1,1],[0,1,1]], float)
    >>> node_penalty_stiffness(X, np.arange(8)[None, :], np.arange(4, 8), 1.0, 0.1).round(12).tolist()
    [0.025, 0.025, 0.025, 0.025]
    """
    X = np.asarray(X, dtype=float)
    conn = np.asarray(conn, dtype=np.int64)
    nodes = np.asarray(nodes, dtype=np.int64)
    factor = check_finite("penalty_factor", factor)
    if factor <= 0.0:
        raise KimaValueError("penalty_factor", f"must be > 0, got {factor}")
    faces, elems = surface_faces(conn, nodes)
    M = np.broadcast_to(np.asarray(wave_modulus, dtype=float), (conn.shape[0],))
    if not np.all(np.isfinite(M)) or np.any(M <= 0.0):
        raise KimaValueError("wave_modulus", "must be finite and > 0")
    A = _quad_area(X[faces])
    h = _hex_volume(X, conn)[elems] / A
    kface = factor * M[elems] * A / h / 4.0
    k = np.zeros(X.shape[0])
    np.add.at(k, faces.ravel(), np.repeat(kface, 4))
    return k[nodes]


# ---- shapes -------------------------------------------------------------------------------


def _spring_ratio(k, mass, dt, dt_crit):
    """``k dt^2 / m`` per node (0 where ``m = 0``) and its central-difference limit
    ``4 (1 - (dt / dt_crit)^2)``; refuses ``dt / dt_crit`` outside (0, 1) (field ``dt``)."""
    s = dt / dt_crit
    if not (0.0 < s < 1.0):
        raise KimaValueError("dt", f"dt / dt_crit must be in (0, 1), got {s}")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(mass > 0, k * dt * dt / mass, 0.0)
    return ratio, 4.0 * (1.0 - s * s)


def _pos(name, value, zero_ok=False):
    v = check_finite(name, value)
    if v < 0.0 or (v == 0.0 and not zero_ok):
        raise KimaValueError(name, f"must be {'>= 0' if zero_ok else '> 0'}, got {v}")
    return v


def check_penalty_floor(value):
    """A run's ``tread_penalty_floor`` argument checked: None, ``"stable"`` or a stiffness > 0
    [Pa/m] (:meth:`SurfaceContact.set_penalty_floor`); anything else is refused naming the field.

    >>> check_penalty_floor("stable"), check_penalty_floor(2e9)
    ('stable', 2000000000.0)
    """
    if value is None or (isinstance(value, str) and value == "stable"):
        return value
    if isinstance(value, (str, bool)):
        raise KimaValueError("tread_penalty_floor", f"must be a stiffness [Pa/m] or 'stable', got {value!r}")
    return _pos("tread_penalty_floor", value)


class Plate:
    """Finite rigid rectangular plate (contact face at body ``zeta = 0``, body above).

    Parameters
    ----------
    length, width : float
        Plate dimensions along body ``xi`` and ``eta`` [m] (seed ch. 7: 280 mm x 60-200 mm).
    thickness : float
        Depth [m] above the face within which nodes are caught (the plate's thickness).
    rim : float
        Edge fade width [m] (default 0: a sharp edge). A node up to ``rim`` beyond an edge
        is still pushed out through the face, with its penetration weighted by
        ``1 - (distance beyond the edge) / rim`` (per direction), so a soil node that
        slides past the edge sheds its load gradually instead of all at once. With
        ``rim`` = half the surface element size this is the reach of the node's own
        tributary strip (the plate runs use that; it vanishes with the mesh size).

    Notes
    -----
    The plate is a solid block: a node inside it (within ``rim`` of the footprint, between
    the face and ``thickness`` above it) leaves through the nearest of the (faded) face, the
    side faces at ``rim`` beyond the edges and the top face, i.e. a node beside a sunk plate, above its
    face, is pushed sideways by the side face, not down through the whole plate. Nodes up to
    ``max(rim, SIDE_FACE_START * thickness)`` above the face always leave through the face (the
    fade alone decides): penalty penetrations under the face stay far below that, so a node at
    the face level on a sharp edge (``rim = 0``) still carries load.
    """

    def __init__(self, length, width, thickness=0.05, rim=0.0):
        self.length = _pos("length", length)
        self.width = _pos("width", width)
        self.thickness = _pos("thickness", thickness)
        self.rim = check_finite("rim", rim)
        if self.rim < 0.0:
            raise KimaValueError("rim", f"must be >= 0 m, got {self.rim}")

    def record(self):
        g = np.zeros(NG)
        g[:5] = KIND_PLATE, 0.5 * self.length, 0.5 * self.width, self.thickness, self.rim
        return g


class BoxFrame:
    """Open rectangular rigid frame (one half of a shear box).

    Parameters
    ----------
    length, width : float
        Inner opening along body ``xi`` and ``eta`` [m].
    height : float
        Frame height [m], from body ``zeta = 0`` upwards.
    wall : float
        Wall thickness [m] (nodes deeper in a wall than this are not caught).
    """

    def __init__(self, length, width, height, wall=0.02):
        self.length = _pos("length", length)
        self.width = _pos("width", width)
        self.height = _pos("height", height)
        self.wall = _pos("wall", wall)

    def record(self):
        g = np.zeros(NG)
        g[:5] = KIND_FRAME, 0.5 * self.length, 0.5 * self.width, self.height, self.wall
        return g


class Wheel:
    """Rigid wheel: a cylinder about body ``eta`` with optional straight tread lugs.

    Parameters
    ----------
    radius, width : float
        Tread radius and width [m] (seed Table 4.1: r = 0.531 m, b = 0.28 m).
    lugs : int
        Number of lugs (0: smooth cylinder).
    lug_height, lug_width : float
        Radial height and circumferential thickness of a lug [m].
    lug_angle : float
        Angle between a lug and the axle [rad], ``|lug_angle| < pi/2``.
    phase : float
        Angle of the first lug in the body's xi-zeta plane (``atan2(zeta, xi)``) [rad].
    """

    def __init__(self, radius, width, lugs=0, lug_height=0.0, lug_width=0.0, lug_angle=0.0, phase=0.0):
        self.radius = _pos("radius", radius)
        self.width = _pos("width", width)
        if int(lugs) != lugs or lugs < 0:
            raise KimaValueError("lugs", f"must be a whole number >= 0, got {lugs!r}")
        self.lugs = int(lugs)
        self.lug_height = _pos("lug_height", lug_height, zero_ok=True)
        self.lug_width = _pos("lug_width", lug_width, zero_ok=True)
        self.lug_angle = check_finite("lug_angle", lug_angle)
        self.phase = check_finite("phase", phase)
        if abs(self.lug_angle) >= 0.5 * math.pi:
            raise KimaValueError("lug_angle", f"must be inside (-pi/2, pi/2), got {self.lug_angle}")
        if self.lugs and (self.lug_height == 0.0 or self.lug_width == 0.0):
            raise KimaValueError("lug_height", "lugs need lug_height > 0 and lug_width > 0")
        if self.lugs and self.lugs * self.lug_width >= 2.0 * math.pi * self.radius:
            raise KimaValueError("lug_width", "the lugs overlap (lugs * lug_width >= 2 pi radius)")

    @classmethod
    def from_tire(cls, tire, **lugs):
        """The wheel of a :class:`solver.model.Tire` (radius ``r``, width ``b``), e.g.
        ``Wheel.from_tire(Tire.bridgestone_10_00_20(), lugs=20, lug_height=0.02, lug_width=0.03)``."""
        return cls(tire.r, tire.b, **lugs)

    def record(self):
        g = np.zeros(NG)
        g[:] = (KIND_WHEEL, self.radius, 0.5 * self.width, self.lugs, self.lug_height, self.lug_width,
                self.lug_angle, self.phase)
        return g


# ---- motion and bodies ------------------------------------------------------------------

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")


class Motion:
    """Motion law of a rigid body, per degree of freedom ``(x, y, z, rx, ry, rz)``.

    Parameters
    ----------
    velocity : callable or array_like (6,), optional
        Imposed velocity ``(v_x, v_y, v_z, w_x, w_y, w_z)`` [m/s, rad/s] in world axes, a
        constant or a function of time ``t`` [s] returning 6 values (sampled at the
        mid-step). For the free degrees of freedom it is the initial velocity.
    displacement : callable, optional
        Instead of ``velocity``: the imposed displacement ``d(t)`` (6 values: translation
        of the reference point [m], rotation angles about the world axes [rad]) from the
        initial pose; the body then sits exactly at ``d(t)`` at every step (the rotation
        increments are applied as rotation vectors, exact for a rotation about one axis).
    free : sequence of str, optional
        Force-controlled degrees of freedom (names from ``DOF_NAMES``); the rest imposed.
    mass : float, optional
        Body mass [kg] (needed if a translation is free).
    inertia : array_like (3,), optional
        Moments of inertia about the world axes through the reference point [kg m^2]
        (needed if a rotation is free; constant, exact for a wheel spinning about its axle).
    load : callable or array_like (6,), optional
        Applied force and moment on the body [N, N m] (e.g. gravity, the wheel load, a
        drive torque), constant or a function of time.
    """

    def __init__(self, velocity=(0, 0, 0, 0, 0, 0), free=(), mass=None, inertia=None, load=(0, 0, 0, 0, 0, 0),
                 displacement=None):
        if displacement is not None and not callable(displacement):
            raise KimaValueError("displacement", "must be a function of time returning 6 values")
        self._displacement = displacement
        self._velocity = velocity if callable(velocity) else _vec6("velocity", velocity)
        self._load = load if callable(load) else _vec6("load", load)
        bad = [d for d in free if d not in DOF_NAMES]
        if bad:
            raise KimaValueError("free", f"unknown degrees of freedom {bad}; use {DOF_NAMES}")
        self.free = np.array([d in free for d in DOF_NAMES])
        self.mass = None if mass is None else _pos("mass", mass)
        self.inertia = None if inertia is None else np.array([_pos("inertia", i) for i in inertia])
        if self.free[:3].any() and self.mass is None:
            raise KimaValueError("mass", "a force-controlled translation needs the body mass")
        if self.free[3:].any() and (self.inertia is None or self.inertia.shape != (3,)):
            raise KimaValueError("inertia", "a force-controlled rotation needs 3 moments of inertia")
        im = np.zeros(6)
        if self.free[:3].any():
            im[:3] = np.where(self.free[:3], 1.0 / self.mass, 0.0)
        if self.free[3:].any():
            im[3:] = np.where(self.free[3:], 1.0 / self.inertia, 0.0)
        self.inv_mass = im
        self.any_free = bool(self.free.any())
        self.free_f = self.free.astype(np.float64)
        if displacement is not None:
            d0 = self.displacement(0.0)
            if np.any(d0 != 0.0):
                raise KimaValueError("displacement", f"must be 0 at t = 0, got {d0.tolist()}")

    def velocity(self, t):
        """Imposed velocity ``(6,)`` at time ``t`` [m/s, rad/s]."""
        if not callable(self._velocity):
            return self._velocity
        return _vec6("velocity", self._velocity(t))

    def displacement(self, t):
        """Imposed displacement ``(6,)`` at time ``t`` [m, rad] (``None`` if velocity driven)."""
        if self._displacement is None:
            return None
        return _vec6("displacement", self._displacement(t))

    def load(self, t):
        """Applied load ``(6,)`` at time ``t`` [N, N m]."""
        if not callable(self._load):
            return self._load
        return _vec6("load", self._load(t))


def _vec6(name, v):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (6,):
        raise KimaValueError(name, f"needs 6 values (x, y, z, rx, ry, rz), got {a.size}")
    if not math.isfinite(a.sum()):
        raise KimaValueError(name, f"must be finite, got {a.tolist()}")
    return a


@njit
def _rodrigues(w0, w1, w2, R):
    """Overwrite ``R (3, 3)`` with the rotation of the rotation vector ``w`` [rad]."""
    th = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    for i in range(3):
        for j in range(3):
            R[i, j] = 1.0 if i == j else 0.0
    if th == 0.0:
        return
    k0, k1, k2 = w0 / th, w1 / th, w2 / th
    s, c1 = math.sin(th), 1.0 - math.cos(th)
    R[0, 0] += c1 * (-k1 * k1 - k2 * k2)
    R[1, 1] += c1 * (-k0 * k0 - k2 * k2)
    R[2, 2] += c1 * (-k0 * k0 - k1 * k1)
    R[0, 1] += -s * k2 + c1 * k0 * k1
    R[1, 0] += s * k2 + c1 * k0 * k1
    R[0, 2] += s * k1 + c1 * k0 * k2
    R[2, 0] += -s * k1 + c1 * k0 * k2
    R[1, 2] += -s * k0 + c1 * k1 * k2
    R[2, 1] += s * k0 + c1 * k1 * k2


@njit
def _move(pose, h, angle):
    """Carry the pose over ``h`` [s] with its velocity: ``c += h v``, ``R = exp(h [w]) R``."""
    for k in range(3):
        pose[k] += h * pose[12 + k]
        angle[k] += h * pose[15 + k]
    if pose[15] != 0.0 or pose[16] != 0.0 or pose[17] != 0.0:
        Q = np.empty((3, 3))
        _rodrigues(h * pose[15], h * pose[16], h * pose[17], Q)
        R = pose[3:12].reshape(3, 3).copy()
        for i in range(3):
            for j in range(3):
                pose[3 + 3 * i + j] = Q[i, 0] * R[0, j] + Q[i, 1] * R[1, j] + Q[i, 2] * R[2, j]


def _rotation(axis_angle):
    """Rotation matrix of a rotation vector [rad] (Rodrigues)."""
    R = np.empty((3, 3))
    w = np.asarray(axis_angle, float)
    _rodrigues(w[0], w[1], w[2], R)
    return R


class RigidBody:
    """A rigid shape with a 6-DOF pose, velocity and motion law.

    Parameters
    ----------
    name : str
        Prefix of the body's history columns.
    shape : Plate, BoxFrame or Wheel
        Geometry in the body frame.
    position : array_like (3,)
        Reference point ``c`` in world coordinates [m] (plate: face centre; frame: bottom
        centre of the opening; wheel: axle centre). Moments are taken about it.
    rotation : array_like (3,) or (3, 3), optional
        Initial orientation: a rotation vector [rad] or a matrix (body -> world).
    motion : Motion, optional
        Motion law (default: held still).

    Attributes
    ----------
    pose : ndarray (18,)
        ``c``, ``R`` (row-major), ``v``, ``w``; ``c``, ``R``, ``v``, ``w`` are views of it.
    force : ndarray (6,)
        Last contact force and moment (about ``c``) of the soil on the body [N, N m].
    penetration : float
        Mean penetration of the nodes in contact, weighted by ``k_n`` (so by their face
        area) [m]: the penalty method's intrusion, to subtract from the body's travel.
    rotation_angle : ndarray (3,)
        Integral of ``w dt`` [rad].
    """

    def __init__(self, name, shape, position, rotation=None, motion=None):
        if not hasattr(shape, "record"):
            raise KimaValueError("shape", f"must be Plate, BoxFrame or Wheel, got {type(shape).__name__}")
        self.name = str(name)
        self.shape = shape
        self.geo = shape.record()
        self.pose = np.zeros(18)
        self.c[:] = [check_finite("position", p) for p in np.asarray(position, float).reshape(3)]
        if rotation is None:
            R = np.eye(3)
        else:
            rot = np.asarray(rotation, float)
            R = _rotation(rot) if rot.shape == (3,) else rot
            if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
                raise KimaValueError("rotation", "must be a rotation vector (3,) or an orthonormal (3, 3) matrix")
        self.R[:] = R
        self.motion = motion or Motion()
        self.pose[12:] = self.motion.velocity(0.0)
        self.rotation_angle = np.zeros(3)
        self.force = np.zeros(6)
        self.penetration = 0.0               # mean penetration of the nodes in contact [m]
        self.t = 0.0
        self._d_prev = np.zeros(6)
        self.X0 = self.c.copy()              # initial reference point [m]

    c = property(lambda self: self.pose[0:3], doc="Reference point [m] (view).")
    R = property(lambda self: self.pose[3:12].reshape(3, 3), doc="Rotation body -> world (view).")
    v = property(lambda self: self.pose[12:15], doc="Velocity [m/s] (view).")
    w = property(lambda self: self.pose[15:18], doc="Angular velocity [rad/s] (view).")

    def move_to(self, t):
        """Carry the pose from the body's time to ``t`` [s] (called first in each step).

        Imposed displacement: the pose lands exactly on ``d(t)`` and the velocity of the
        interval is the displacement increment over its length. Otherwise the half-step
        velocity set by :meth:`set_velocity` carries it. Returns the interval length [s]."""
        h = t - self.t
        if h <= 0.0:
            return 0.0
        mo = self.motion
        d = mo.displacement(t)
        if d is not None:
            imposed = ~mo.free
            vel = self.pose[12:]
            vel[imposed] = (d - self._d_prev)[imposed] / h
            self._d_prev = d
        _move(self.pose, h, self.rotation_angle)
        self.t = t
        return h

    def set_velocity(self, t, h, dt, contact):
        """Velocity of the next interval: free dofs ``v += (h + dt)/2 (F + load) / m``
        (central differences; ``h`` the last interval, ``dt`` the next step [s]), imposed
        dofs ``v(t + dt/2)`` (velocity law; displacement laws set it in :meth:`move_to`)."""
        mo = self.motion
        vel = self.pose[12:]
        if mo.any_free:
            vel += 0.5 * (h + dt) * (contact + mo.load(t)) * mo.inv_mass * mo.free_f
        if mo._displacement is None:
            imposed = ~mo.free
            vel[imposed] = mo.velocity(t + 0.5 * dt)[imposed]


class RigidContact:
    """Penalty contact of soil nodes against rigid bodies: a force provider of the engine.

    Protocol (the FE module's contract): ``apply(t, dt, x, v, f)`` adds the contact
    forces to ``f (nn, 3)`` in place, records each body's contact force and moment, and
    advances the bodies; ``energy()`` returns the accumulated energies [J];
    ``history()`` the recorded time histories (1-D arrays).

    Parameters
    ----------
    bodies : sequence of RigidBody
        The rigid bodies.
    nodes : array_like of int
        Slave nodes (e.g. the soil surface node set).
    kn : float or array_like (ns,)
        Normal penalty stiffness per slave node [N/m] (see :func:`node_penalty_stiffness`
        and :meth:`from_mesh`).
    mass : array_like (ns,), optional
        Lumped masses of the slave nodes [kg] (for contact damping and the stability check).
    mu : float
        Coulomb friction coefficient (default 0.6, seed section 5.3).
    tangent_ratio : float
        ``k_t / k_n`` (default 1).
    damping_ratio : float
        Normal contact damping as a fraction of critical, ``c_n = 2 zeta sqrt(k_n m)``.
    record_every : int
        Record the history every this many steps (always the first and the last call).
    """

    def __init__(self, bodies, nodes, kn, mass=None, mu=MU_TREAD_SOIL, tangent_ratio=1.0,
                 damping_ratio=0.0, record_every=1):
        self.bodies = list(bodies)
        if not self.bodies or not all(isinstance(b, RigidBody) for b in self.bodies):
            raise KimaValueError("bodies", "needs one or more RigidBody")
        names = [b.name for b in self.bodies]
        if len(set(names)) != len(names):
            raise KimaValueError("bodies", f"body names must be unique, got {names}")
        self.nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        ns = self.nodes.size
        kn = np.broadcast_to(np.asarray(kn, dtype=float), (ns,)).copy()
        if not np.all(np.isfinite(kn)) or np.any(kn < 0.0):
            raise KimaValueError("kn", "penalty stiffness must be finite and >= 0")
        self.mu = check_finite("mu", mu)
        if self.mu < 0.0:
            raise KimaValueError("mu", f"must be >= 0, got {self.mu}")
        ratio = _pos("tangent_ratio", tangent_ratio)
        zeta = _pos("damping_ratio", damping_ratio, zero_ok=True)
        self.mass = None if mass is None else np.broadcast_to(np.asarray(mass, float), (ns,)).copy()
        if zeta > 0.0 and self.mass is None:
            raise KimaValueError("mass", "contact damping needs the slave node masses")
        cn = np.zeros(ns) if zeta == 0.0 else 2.0 * zeta * np.sqrt(kn * self.mass)
        self.stiff = np.ascontiguousarray(np.stack([kn, ratio * kn, cn], axis=1))
        # nodes on no face get kn = 0: give them a tiny kt to keep the return mapping finite
        self.stiff[self.stiff[:, 1] == 0.0, 1] = 1e-300
        if int(record_every) < 1:
            raise KimaValueError("record_every", f"must be >= 1, got {record_every}")
        self.record_every = int(record_every)
        nb = len(self.bodies)
        self.ft = np.zeros((nb, ns, 3))
        self._fnode = np.zeros((ns, 3))
        self._en = np.zeros((ns, 5))
        self._res = np.zeros(11)
        self._energy = dict(contact_work=0.0, contact_friction=0.0, contact_damping=0.0,
                            contact_elastic=0.0)
        self._elastic = np.zeros(nb)
        self._cols = self.columns()
        self._buf = np.zeros((1024, len(self._cols)))
        self._nrec = 0
        self._pending = False
        self.steps = 0
        self.t = 0.0

    @classmethod
    def from_mesh(cls, bodies, X, conn, nodes, wave_modulus, mass=None, penalty_factor=PENALTY_FACTOR, **kw):
        """Build with ``k_n = penalty_factor * M * A / h`` per slave node (module docstring).

        Parameters
        ----------
        bodies : sequence of RigidBody
        X : ndarray (nn, 3)
            Reference node coordinates [m].
        conn : ndarray (ne, 8) int64
            Connectivity.
        nodes : array_like of int
            Slave nodes.
        wave_modulus : float or ndarray (ne,)
            P-wave modulus of the elements [Pa].
        mass : ndarray (nn,), optional
            Lumped masses of all nodes [kg] (the slave ones are taken).
        penalty_factor : float
            See :func:`node_penalty_stiffness`.
        """
        nodes = np.asarray(nodes, dtype=np.int64)
        kn = node_penalty_stiffness(X, conn, nodes, wave_modulus, penalty_factor)
        m = None if mass is None else np.asarray(mass, float)[nodes]
        return cls(bodies, nodes, kn, mass=m, **kw)

    # -- the provider protocol ------------------------------------------------------------

    def check_stability(self, dt, dt_crit):
        """Refuse a penalty stiffness that would make the explicit step unstable.

        Requires ``max(k_n, k_t) dt^2 / m <= 4 (1 - (dt/dt_crit)^2)`` for every slave node
        (module docstring). Raises :class:`KimaValueError` (field ``penalty_factor``).
        """
        if self.mass is None:
            raise KimaValueError("mass", "the stability check needs the slave node masses")
        k = np.maximum(self.stiff[:, 0], self.stiff[:, 1])
        ratio, limit = _spring_ratio(k, self.mass, dt, dt_crit)
        worst = int(np.argmax(ratio))
        if ratio[worst] > limit:
            raise KimaValueError(
                "penalty_factor", f"contact spring too stiff for dt = {dt:.3e} s at node "
                f"{int(self.nodes[worst])}: k dt^2/m = {ratio[worst]:.3g} > {limit:.3g}; lower the "
                "penalty factor or the time-step safety factor")
        return float(ratio.max()), limit

    def apply(self, t, dt, x, v, f):
        """Bring the bodies to time ``t``, add their contact forces at ``t`` to ``f`` and
        set their velocities for the next step.

        Parameters
        ----------
        t : float
            Time [s] of the node positions ``x``.
        dt : float
            The step [s] the engine is taking next (an estimate is fine: each body is
            carried over the real interval at the next call).
        x : ndarray (nn, 3)
            Current node positions [m].
        v : ndarray (nn, 3)
            Node velocities of the interval that ended at ``t`` [m/s] (central
            differences: ``v_{n-1/2}``).
        f : ndarray (nn, 3)
            Nodal force array [N], added to in place.
        """
        t = float(t)
        dt = float(dt)
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0):
            raise KimaValueError("dt", f"time and step must be finite (t = {t}, dt = {dt})")
        if t < self.t:
            raise KimaValueError("t", f"time went backwards: {t} s after {self.t} s")
        res = self._res
        work = 0.0
        for ib, b in enumerate(self.bodies):
            h = b.move_to(t)
            vel = b.pose[12:].copy()          # the velocity that carried the last interval
            kernel = contact_array if self.nodes.size >= PARALLEL_MIN_NODES else contact_array_serial
            kernel(b.geo, b.pose, x, v, self.nodes, self.stiff, self.mu, h, self.ft[ib], self._fnode, self._en)
            _scatter(self.nodes, self._fnode, self._en, x, b.c, f, res)
            self._energy["contact_friction"] += res[6]
            self._energy["contact_damping"] += res[7]
            self._elastic[ib] = res[8]
            # work of the body on the soil over the last interval (trapezoidal, as the
            # engine's external work): -(F_prev + F_now)/2 . (v, w) h
            work -= 0.5 * float((b.force + res[:6]) @ vel) * h
            b.force[:] = res[:6]
            b.penetration = res[9] / res[10] if res[10] > 0.0 else 0.0
            b.set_velocity(t, h, dt, b.force)
        self._energy["contact_work"] += work
        self._energy["contact_elastic"] = float(self._elastic.sum())
        self.t = t
        self._record(t)

    def _record(self, t):
        buf = self._buf
        if self._nrec >= buf.shape[0]:
            self._buf = buf = np.concatenate([buf, np.zeros_like(buf)])
        row = buf[self._nrec]
        row[0] = t
        k = 1
        for b in self.bodies:
            row[k:k + 6] = b.force
            row[k + 6:k + 18] = b.pose[[0, 1, 2, 12, 13, 14, 15, 16, 17]].tolist() + b.rotation_angle.tolist()
            row[k + 18] = b.penetration
            k += 19
        for e in self._energy.values():
            row[k] = e
            k += 1
        if self.steps % self.record_every == 0:
            self._nrec += 1            # keep this row; otherwise it is overwritten next time
            self._pending = False
        else:
            self._pending = True
        self.steps += 1

    def energy(self):
        """Accumulated contact energies [J]: ``contact_work`` (by the bodies on the soil),
        ``contact_friction``, ``contact_damping`` (dissipated) and ``contact_elastic`` (stored now)."""
        return dict(self._energy)

    def columns(self):
        """Names of the history columns (SI suffixes)."""
        cols = ["time_s"]
        for b in self.bodies:
            n = b.name
            cols += [f"{n}_F_x_N", f"{n}_F_y_N", f"{n}_F_z_N", f"{n}_M_x_Nm", f"{n}_M_y_Nm", f"{n}_M_z_Nm",
                     f"{n}_x_m", f"{n}_y_m", f"{n}_z_m", f"{n}_v_x_m_s", f"{n}_v_y_m_s", f"{n}_v_z_m_s",
                     f"{n}_w_x_rad_s", f"{n}_w_y_rad_s", f"{n}_w_z_rad_s",
                     f"{n}_rot_x_rad", f"{n}_rot_y_rad", f"{n}_rot_z_rad", f"{n}_penetration_m"]
        cols += [f"{k}_J" for k in self._energy]
        return cols

    def history(self):
        """Recorded history: a dict of 1-D arrays (read-only views, last row = now).

        A row at time ``t`` holds each body's contact force and moment at ``t`` (the soil
        on the body, moment about the reference point), its position, the velocity of the
        coming step, the accumulated rotation angle, and the contact energies to ``t``.
        Rows are kept every ``record_every`` calls; the latest call is always the last row.
        """
        n = self._nrec + (1 if self._pending else 0)
        out = {}
        for k, c in enumerate(self._cols):
            col = self._buf[:n, k]
            col.flags.writeable = False
            out[c] = col
        return out

    def body(self, name):
        """The body called ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise KimaValueError("name", f"no body {name!r}; bodies: {[b.name for b in self.bodies]}")


# ---- deformable-deformable contact (node-to-surface, two-pass) --------------------------------
#
# Scalar kernels (:func:`project_quad`) -> array kernels (:func:`surface_search`,
# :func:`surface_contact_array`, ``prange`` over the slave nodes) -> the Python provider
# :class:`SurfaceContact` (docs/fe_contact.md "Deformable-deformable contact").

#: Projections this far outside a face's parameter square (in the parameters, of 1) still count.
PROJ_TOL = 0.02
#: Columns of the per-slave output record of :func:`surface_contact_array`.
SC_F, SC_W, SC_FRIC, SC_ELAST, SC_FN, SC_D, SC_FACE, SC_NCOL = 0, 3, 7, 8, 9, 10, 11, 12


@njit
def project_quad(x, face, p):
    """Closest point of a point on a bilinear quadrilateral (Newton on the parameters).

    Parameters
    ----------
    x : ndarray (nn, 3)
        Node positions [m].
    face : ndarray (4,) int64
        Face nodes, ordered so that ``x_r x x_s`` points out of the face's body.
    p : ndarray (3,) or tuple
        The point [m].

    Returns
    -------
    tuple
        ``r, s`` the parameters in [-1, 1]^2 of the unconstrained projection (clipped to
        ``[-1.5, 1.5]``), ``g`` the signed normal gap ``(p - x(r, s)) . n`` [m] (negative:
        the point is inside the body), and the unit outward normal ``n0, n1, n2`` at ``(r, s)``.

    Examples
    --------
    The unit square at z = 0 (normal +z) and a point 0.1 below its centre:

    >>> x = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> r, s, g, n0, n1, n2 = project_quad(x, np.arange(4), np.array([0.5, 0.5, -0.1]))
    >>> round(r, 9) + 0.0, round(s, 9) + 0.0, round(g, 9), n2
    (0.0, 0.0, -0.1, 1.0)
    """
    a, b, c, d = face[0], face[1], face[2], face[3]
    r = 0.0
    s = 0.0
    n0 = n1 = n2 = 0.0
    g = 0.0
    for it in range(8):
        # x(r, s) = sum N_a x_a, N_a = (1 +- r)(1 +- s)/4 in the order (-,-),(+,-),(+,+),(-,+)
        na = 0.25 * (1.0 - r) * (1.0 - s)
        nb = 0.25 * (1.0 + r) * (1.0 - s)
        nc = 0.25 * (1.0 + r) * (1.0 + s)
        nd = 0.25 * (1.0 - r) * (1.0 + s)
        e0 = p[0] - (na * x[a, 0] + nb * x[b, 0] + nc * x[c, 0] + nd * x[d, 0])
        e1 = p[1] - (na * x[a, 1] + nb * x[b, 1] + nc * x[c, 1] + nd * x[d, 1])
        e2 = p[2] - (na * x[a, 2] + nb * x[b, 2] + nc * x[c, 2] + nd * x[d, 2])
        # tangents dx/dr, dx/ds and the twist d2x/drds
        tr0 = 0.25 * ((1.0 - s) * (x[b, 0] - x[a, 0]) + (1.0 + s) * (x[c, 0] - x[d, 0]))
        tr1 = 0.25 * ((1.0 - s) * (x[b, 1] - x[a, 1]) + (1.0 + s) * (x[c, 1] - x[d, 1]))
        tr2 = 0.25 * ((1.0 - s) * (x[b, 2] - x[a, 2]) + (1.0 + s) * (x[c, 2] - x[d, 2]))
        ts0 = 0.25 * ((1.0 - r) * (x[d, 0] - x[a, 0]) + (1.0 + r) * (x[c, 0] - x[b, 0]))
        ts1 = 0.25 * ((1.0 - r) * (x[d, 1] - x[a, 1]) + (1.0 + r) * (x[c, 1] - x[b, 1]))
        ts2 = 0.25 * ((1.0 - r) * (x[d, 2] - x[a, 2]) + (1.0 + r) * (x[c, 2] - x[b, 2]))
        w0 = 0.25 * (x[a, 0] - x[b, 0] + x[c, 0] - x[d, 0])
        w1 = 0.25 * (x[a, 1] - x[b, 1] + x[c, 1] - x[d, 1])
        w2 = 0.25 * (x[a, 2] - x[b, 2] + x[c, 2] - x[d, 2])
        n0 = tr1 * ts2 - tr2 * ts1
        n1 = tr2 * ts0 - tr0 * ts2
        n2 = tr0 * ts1 - tr1 * ts0
        nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if nn <= 0.0:
            return r, s, 0.0, 0.0, 0.0, 0.0
        n0 /= nn
        n1 /= nn
        n2 /= nn
        g = e0 * n0 + e1 * n1 + e2 * n2
        if it == 7:
            break
        # Newton on R = (e . t_r, e . t_s) = 0
        rr = e0 * tr0 + e1 * tr1 + e2 * tr2
        rs = e0 * ts0 + e1 * ts1 + e2 * ts2
        k11 = tr0 * tr0 + tr1 * tr1 + tr2 * tr2
        k22 = ts0 * ts0 + ts1 * ts1 + ts2 * ts2
        k12 = tr0 * ts0 + tr1 * ts1 + tr2 * ts2 - (e0 * w0 + e1 * w1 + e2 * w2)
        det = k11 * k22 - k12 * k12
        if det <= 0.0:
            break
        dr = (k22 * rr - k12 * rs) / det
        ds = (k11 * rs - k12 * rr) / det
        rn = min(max(r + dr, -1.5), 1.5)
        sn = min(max(s + ds, -1.5), 1.5)
        if rn == r and sn == s:
            # a fixed point (the update is lost in the last bit, or clipped): every further
            # pass would repeat this one exactly, so stop here (the same result, sooner)
            break
        r = rn
        s = sn
        if abs(dr) + abs(ds) < 1e-12:
            # one more pass evaluates e and n at the converged point
            continue
    return r, s, g, n0, n1, n2


@njit
def _cell(p0, p1, p2, lo, inv, dims):
    i = min(max(int((p0 - lo[0]) * inv), 0), dims[0] - 1)
    j = min(max(int((p1 - lo[1]) * inv), 0), dims[1] - 1)
    k = min(max(int((p2 - lo[2]) * inv), 0), dims[2] - 1)
    return i, j, k


@njit
def surface_search(x, slaves, faces, margin, ptr, cand, capacity):
    """Bucket search: the master faces whose bounding box (grown by ``margin``) holds each slave.

    The faces are hashed by their box centres into a uniform grid of cell size at least
    the largest grown box, so a face whose box holds a slave is in the slave's cell or one
    of its 26 neighbours.

    Parameters
    ----------
    x : ndarray (nn, 3)
        Node positions [m].
    slaves : ndarray (ns,) int64
        Slave nodes.
    faces : ndarray (nf, 4) int64
        Master faces.
    margin : float
        Growth of each face's box [m] (the search's look-ahead).
    ptr : ndarray (ns + 1,) int64
        Output: candidate list of slave ``j`` is ``cand[ptr[j]:ptr[j + 1]]``.
    cand : ndarray (capacity,) int64
        Output: candidate face numbers.
    capacity : int
        Size of ``cand``.

    Returns
    -------
    int
        Number of candidates found (more than ``capacity``: the lists are incomplete and the
        caller must search again with a larger ``cand``).
    """
    nf = faces.shape[0]
    ns = slaves.shape[0]
    bmin = np.empty((nf, 3))
    bmax = np.empty((nf, 3))
    size = 0.0
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for f in range(nf):
        for d in range(3):
            a = x[faces[f, 0], d]
            b = a
            for q in range(1, 4):
                v = x[faces[f, q], d]
                a = min(a, v)
                b = max(b, v)
            bmin[f, d] = a - margin
            bmax[f, d] = b + margin
            size = max(size, bmax[f, d] - bmin[f, d])
            lo[d] = min(lo[d], bmin[f, d])
            hi[d] = max(hi[d], bmax[f, d])
    ptr[0] = 0
    if nf == 0:
        for j in range(ns):
            ptr[j + 1] = 0
        return 0
    inv = 1.0 / size
    dims = np.empty(3, np.int64)
    for d in range(3):
        dims[d] = max(int((hi[d] - lo[d]) * inv) + 1, 1)
    key = np.empty(nf, np.int64)
    for f in range(nf):
        i, j, k = _cell(0.5 * (bmin[f, 0] + bmax[f, 0]), 0.5 * (bmin[f, 1] + bmax[f, 1]),
                        0.5 * (bmin[f, 2] + bmax[f, 2]), lo, inv, dims)
        key[f] = i + dims[0] * (j + dims[1] * k)
    order = np.argsort(key)
    skey = key[order]
    n = 0
    for j in range(ns):
        p0, p1, p2 = x[slaves[j], 0], x[slaves[j], 1], x[slaves[j], 2]
        inside = (lo[0] <= p0 <= hi[0]) and (lo[1] <= p1 <= hi[1]) and (lo[2] <= p2 <= hi[2])
        if inside:
            ci, cj, ck = _cell(p0, p1, p2, lo, inv, dims)
            for di in range(max(ci - 1, 0), min(ci + 2, dims[0])):
                for dj in range(max(cj - 1, 0), min(cj + 2, dims[1])):
                    for dk in range(max(ck - 1, 0), min(ck + 2, dims[2])):
                        kk = di + dims[0] * (dj + dims[1] * dk)
                        q = np.searchsorted(skey, kk)
                        while q < nf and skey[q] == kk:
                            f = order[q]
                            if (bmin[f, 0] <= p0 <= bmax[f, 0] and bmin[f, 1] <= p1 <= bmax[f, 1]
                                    and bmin[f, 2] <= p2 <= bmax[f, 2]):
                                if n < capacity:
                                    cand[n] = f
                                n += 1
                            q += 1
        ptr[j + 1] = n
    return n


def _surface_loop(x, v, slaves, faces, ptr, cand, kslave, kface, par, ft, out):
    """Penalty forces of slave nodes against master faces (loop over the slave nodes).

    Parameters
    ----------
    x, v : ndarray (nn, 3)
        Node positions [m] and velocities [m/s].
    slaves : ndarray (ns,) int64
    faces : ndarray (nf, 4) int64
        Master faces (outward node order).
    ptr, cand : ndarray int64
        Candidate faces of each slave (:func:`surface_search`).
    kslave : ndarray (ns, 2)
        Per slave its face-area share ``A`` [m^2] and its element layer's ``M / h`` [Pa/m].
    kface : ndarray (nf, 2)
        Per master face its element layer's ``M / h`` [Pa/m] and the largest penetration it
        takes [m] (deeper nodes are not in contact with it: the far side of a thin body).
    par : ndarray (4,)
        ``penalty_factor, tangent_ratio, mu, dt``.
    ft : ndarray (ns, 4)
        Tangential spring forces [N] (3) and the spring's stiffness ``k_t`` [N/m] (state, in
        place; ``k_t = 0``: not in contact).
    out : ndarray (ns, SC_NCOL)
        Output per slave: force on the slave [N] (3), the master face's shape-function
        weights (4), friction dissipation increment [J], stored spring energy [J], normal
        force [N], penetration [m], master face (-1: none).
    """
    ns = slaves.shape[0]
    factor, ratio, mu, dt = par[0], par[1], par[2], par[3]
    for j in prange(ns):
        i = slaves[j]
        p = (x[i, 0], x[i, 1], x[i, 2])
        best = -1
        bg = 0.0
        br = 0.0
        bs = 0.0
        b0 = b1 = b2 = 0.0
        bdist = np.inf
        for q in range(ptr[j], ptr[j + 1]):
            fc = cand[q]
            r, s, g, n0, n1, n2 = project_quad(x, faces[fc], p)
            if abs(r) > 1.0 + PROJ_TOL or abs(s) > 1.0 + PROJ_TOL:
                continue
            if g < -kface[fc, 1]:
                continue
            if abs(g) < bdist:
                bdist = abs(g)
                best = fc
                bg, br, bs, b0, b1, b2 = g, r, s, n0, n1, n2
        for c in range(SC_NCOL):
            out[j, c] = 0.0
        out[j, SC_FACE] = -1.0
        if best < 0 or bg >= 0.0:
            # separation releases the tangential spring: its energy is dissipated (booked as
            # friction, so the contact's energy identity holds)
            if ft[j, 3] > 0.0:
                out[j, SC_FRIC] = 0.5 * (ft[j, 0] ** 2 + ft[j, 1] ** 2 + ft[j, 2] ** 2) / ft[j, 3]
            ft[j, 0] = 0.0
            ft[j, 1] = 0.0
            ft[j, 2] = 0.0
            ft[j, 3] = 0.0
            continue
        br = min(max(br, -1.0), 1.0)
        bs = min(max(bs, -1.0), 1.0)
        w = ((1.0 - br) * (1.0 - bs) * 0.25, (1.0 + br) * (1.0 - bs) * 0.25,
             (1.0 + br) * (1.0 + bs) * 0.25, (1.0 - br) * (1.0 + bs) * 0.25)
        fnodes = faces[best]
        vr0 = v[i, 0]
        vr1 = v[i, 1]
        vr2 = v[i, 2]
        for a in range(4):
            vr0 -= w[a] * v[fnodes[a], 0]
            vr1 -= w[a] * v[fnodes[a], 1]
            vr2 -= w[a] * v[fnodes[a], 2]
        kn = factor * kslave[j, 0] * min(kslave[j, 1], kface[best, 0])     # M A / h of the softer side
        k = np.empty(3)
        k[0] = kn
        k[1] = max(ratio * kn, 1e-300)
        k[2] = 0.0
        d = -bg
        f0, f1, f2, e0, e1, e2 = node_force(d, (b0, b1, b2), (vr0, vr1, vr2), ft[j, :3], k, mu, dt)
        ft[j, 3] = k[1]
        out[j, SC_F] = f0
        out[j, SC_F + 1] = f1
        out[j, SC_F + 2] = f2
        for a in range(4):
            out[j, SC_W + a] = w[a]
        out[j, SC_FRIC] = e0
        out[j, SC_ELAST] = e2
        out[j, SC_FN] = kn * d
        out[j, SC_D] = d
        out[j, SC_FACE] = best


#: Parallel array kernel (``prange`` over the slave nodes).
surface_contact_array = pjit(_surface_loop)
#: The same loop compiled serially (small slave sets).
surface_contact_array_serial = njit(_surface_loop)


@njit
def _surface_scatter(slaves, faces, out, f, res):
    """Add each slave's force and the opposite share ``-w_a f`` on its master face's nodes to
    ``f``. ``res``: sum of the forces on the slaves (3) [N], friction and stored energy [J],
    normal force [N], largest penetration [m], slaves in contact."""
    for k in range(8):
        res[k] = 0.0
    for j in range(slaves.shape[0]):
        fc = int(out[j, SC_FACE])
        if fc < 0:
            continue
        i = slaves[j]
        f0, f1, f2 = out[j, SC_F], out[j, SC_F + 1], out[j, SC_F + 2]
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2
        for a in range(4):
            w = out[j, SC_W + a]
            m = faces[fc, a]
            f[m, 0] -= w * f0
            f[m, 1] -= w * f1
            f[m, 2] -= w * f2
        res[0] += f0
        res[1] += f1
        res[2] += f2
        res[3] += out[j, SC_FRIC]
        res[4] += out[j, SC_ELAST]
        res[5] += out[j, SC_FN]
        res[6] = max(res[6], out[j, SC_D])
        res[7] += 1.0


def _outward_faces(X, conn, nodes):
    """Faces of ``conn`` on the node set, ordered so ``x_r x x_s`` points out of their element,
    with their elements (reference configuration)."""
    faces, elems = surface_faces(conn, nodes)
    if faces.shape[0] == 0:
        return faces, elems
    P = X[faces]
    nrm = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    out = P.mean(axis=1) - X[conn[elems]].mean(axis=1)
    flip = np.einsum("ij,ij->i", nrm, out) < 0.0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return np.ascontiguousarray(faces), elems


class _Pass:
    """One slave set against one master face set (the arrays of :func:`surface_contact_array`)."""

    def __init__(self, X, conn, M, slaves, master_nodes, depth_factor):
        self.slaves = np.ascontiguousarray(np.unique(np.asarray(slaves, dtype=np.int64)))
        self.faces, fe = _outward_faces(X, conn, master_nodes)
        if self.faces.shape[0] == 0:
            raise KimaValueError("surface", "the master node set holds no complete element face")
        vol = _hex_volume(X, conn)
        A = _quad_area(X[self.faces])
        self.kface = np.ascontiguousarray(np.stack([M[fe] / (vol[fe] / A), depth_factor * vol[fe] / A], axis=1))
        sf, se = _outward_faces(X, conn, self.slaves)
        if sf.shape[0] == 0:
            raise KimaValueError("surface", "the slave node set holds no complete element face")
        As = _quad_area(X[sf])
        area = np.zeros(X.shape[0])
        mh = np.zeros(X.shape[0])
        wsum = np.zeros(X.shape[0])
        np.add.at(area, sf.ravel(), np.repeat(As / 4.0, 4))
        np.add.at(mh, sf.ravel(), np.repeat(As / 4.0 * M[se] / (vol[se] / As), 4))
        np.add.at(wsum, sf.ravel(), np.repeat(As / 4.0, 4))
        s = self.slaves
        with np.errstate(invalid="ignore", divide="ignore"):
            mod = np.where(wsum[s] > 0.0, mh[s] / np.maximum(wsum[s], 1e-300), 0.0)
        self.kslave = np.ascontiguousarray(np.stack([area[s], mod], axis=1))
        ns = s.size
        self.ft = np.zeros((ns, 4))
        self.out = np.zeros((ns, SC_NCOL))
        self.ptr = np.zeros(ns + 1, dtype=np.int64)
        self.cand = np.zeros(max(16, 8 * ns), dtype=np.int64)

    def search(self, x, margin):
        while True:
            n = surface_search(x, self.slaves, self.faces, margin, self.ptr, self.cand, self.cand.size)
            if n <= self.cand.size:
                return n
            self.cand = np.zeros(2 * n, dtype=np.int64)


class SurfaceContact:
    """Penalty contact with Coulomb friction between two deformable surfaces of one model.

    Node-to-surface: the nodes of one surface (the *slaves*) are pushed out of the bilinear
    faces of the other (the *master*) along the face's outward normal at the closest point,
    by ``f_n = k_n d`` (``d`` the penetration); the master face's nodes take the opposite
    force shared by the shape functions at that point, so every pair of forces cancels.
    With ``two_pass=True`` (default) the roles are also swapped (the master's nodes against
    the slave's faces), so neither surface's nodes go through the other's faces.
    Friction: the regularised Coulomb law of :func:`node_force` (an elastic tangential spring
    ``k_t = tangent_ratio k_n`` on the relative velocity ``v_s - sum_a N_a v_a``, returned
    to the cone ``|f_t| <= mu f_n``; seed section 5.3, mu = 0.6).

    A force provider of the engine (``apply``, ``energy``, ``history``; docs/fe.md).

    Parameters
    ----------
    X : ndarray (nn, 3)
        Reference node coordinates [m].
    conn : ndarray (ne, 8) int64
        Connectivity (VTK_HEXAHEDRON order).
    surface_a, surface_b : array_like of int
        Node sets of the two surfaces (e.g. the tire's tread and the soil's top); the faces
        are the element faces with all four nodes in the set.
    wave_modulus : float or ndarray (ne,)
        P-wave modulus ``M = K + 4 G / 3`` of each element [Pa].
    mass : ndarray (nn,), optional
        Lumped node masses [kg] (for :meth:`check_stability`).
    mu : float
        Coulomb friction coefficient (default 0.6, seed section 5.3).
    penalty_factor : float
        ``k_n = penalty_factor * A_s * max(min(M_s / h_s, M_f / h_f), penalty_floor)``: the
        stiffness of the softer element layer under the slave's face share ``A_s`` (as
        :class:`RigidContact`'s), at least the floor.
    penalty_floor : float
        Smallest layer stiffness ``M / h`` the penalty takes [Pa/m] (default 0: the softer
        layer's own). A soft surface layer (a tire's smeared tread foundation) otherwise makes a
        penalty so soft that the surfaces overlap by a good part of an element
        (docs/fe_contact.md "A floor on the penalty"); :meth:`stable_penalty_floor` finds the
        largest floor the explicit step allows, :meth:`set_penalty_floor` applies one.
    tangent_ratio : float
        ``k_t / k_n``.
    two_pass : bool
        Also push ``surface_b``'s nodes out of ``surface_a``'s faces.
    search_every : int
        Rebuild the candidate lists every this many calls (and earlier, whenever a surface
        node has moved by more than ``margin / 2`` since the last search).
    margin : float, optional
        Growth of each face's search box [m] (default: the mean face size of both surfaces).
    depth_factor : float
        A master face takes penetrations up to ``depth_factor * h_f`` (its element's size
        normal to it); deeper nodes are taken for the far side of the body.
    name : str
        Prefix of the energy and history names.
    """

    def __init__(self, X, conn, surface_a, surface_b, wave_modulus, mass=None, mu=MU_TREAD_SOIL,
                 penalty_factor=PENALTY_FACTOR, tangent_ratio=1.0, two_pass=True, search_every=10,
                 margin=None, depth_factor=1.0, name="surface", penalty_floor=0.0):
        X = np.ascontiguousarray(np.asarray(X, dtype=float))
        conn = np.ascontiguousarray(np.asarray(conn, dtype=np.int64))
        if X.ndim != 2 or X.shape[1] != 3 or not np.all(np.isfinite(X)):
            raise KimaValueError("X", "node coordinates must be a finite (nn, 3) array")
        M = np.broadcast_to(np.asarray(wave_modulus, dtype=float), (conn.shape[0],)).copy()
        if not np.all(np.isfinite(M)) or np.any(M <= 0.0):
            raise KimaValueError("wave_modulus", "must be finite and > 0")
        a = np.unique(np.asarray(surface_a, dtype=np.int64))
        b = np.unique(np.asarray(surface_b, dtype=np.int64))
        if a.size == 0 or b.size == 0:
            raise KimaValueError("surface", "both surfaces need nodes")
        if np.intersect1d(a, b).size:
            raise KimaValueError("surface", "the two surfaces share nodes")
        self.mu = check_finite("mu", mu)
        if self.mu < 0.0:
            raise KimaValueError("mu", f"must be >= 0, got {self.mu}")
        self.factor = _pos("penalty_factor", penalty_factor)
        self.ratio = _pos("tangent_ratio", tangent_ratio)
        depth_factor = _pos("depth_factor", depth_factor)
        if int(search_every) < 1:
            raise KimaValueError("search_every", f"must be >= 1, got {search_every}")
        self.search_every = int(search_every)
        self.passes = [_Pass(X, conn, M, a, b, depth_factor)]
        if two_pass:
            self.passes.append(_Pass(X, conn, M, b, a, depth_factor))
        # the layers' own M / h, kept for set_penalty_floor
        self._layers = [(p.kslave[:, 1].copy(), p.kface[:, 0].copy()) for p in self.passes]
        self.penalty_floor = 0.0
        self.set_penalty_floor(penalty_floor)
        sizes = np.concatenate([np.sqrt(_quad_area(X[p.faces])) for p in self.passes])
        self.margin = float(sizes.mean()) if margin is None else _pos("margin", margin)
        self.mass = None if mass is None else np.asarray(mass, dtype=float).reshape(-1)
        self.name = str(name)
        self._X = X
        self.nodes = np.union1d(a, b)               # every node the contact can push
        self._x_search = None
        self._x_prev = None
        self._f_prev = np.zeros((self.nodes.size, 3))
        self._fused = None                          # buffers of the fused path (_apply_fused)
        self._f = np.zeros((X.shape[0], 3))
        self._res = np.zeros(8)
        self._par = np.zeros(4)
        self.searches = 0
        self.calls = 0
        self.t = 0.0
        self.work = 0.0
        self.friction = 0.0
        self.elastic = 0.0
        self.force = np.zeros(3)          # total force of surface b on surface a [N]
        self.normal_force = 0.0           # sum of the normal forces of the passes [N]
        self.max_penetration = 0.0        # [m]
        self.n_contact = 0

    @classmethod
    def from_model(cls, model, surface_a, surface_b, **kw):
        """Build for an :class:`~solver.fe.explicit.FEModel` (its mesh, the materials' wave
        moduli and the lumped masses); ``surface_*`` are node-set names or node arrays."""
        from .material import wave_modulus
        mesh = model.mesh

        def nodes(s):
            return mesh.node_sets[s] if isinstance(s, str) else np.asarray(s, np.int64)

        Mm = np.array([wave_modulus(np.ascontiguousarray(row)) for row in model.props_table])
        M = Mm[mesh.elem_mat]
        rho = model.props_table[mesh.elem_mat, 1]
        m = np.zeros(mesh.n_nodes)
        np.add.at(m, mesh.conn, np.repeat((rho * mesh.volumes() / 8.0)[:, None], 8, axis=1))
        return cls(mesh.X, mesh.conn, nodes(surface_a), nodes(surface_b), M, mass=m, **kw)

    def set_penalty_floor(self, floor):
        """Set the smallest layer stiffness ``M / h`` of the penalty [Pa/m] (0: none).

        Every slave's and face's layer modulus becomes ``max(M / h, floor)``, so a pair's
        ``k_n = penalty_factor * A_s * max(min(M_s / h_s, M_f / h_f), floor)``; with 0 the
        arrays are the layers' own, bit for bit.
        """
        floor = check_finite("penalty_floor", floor)
        if floor < 0.0:
            raise KimaValueError("penalty_floor", f"must be >= 0 Pa/m, got {floor}")
        for p, (ks, kf) in zip(self.passes, self._layers):
            p.kslave[:, 1] = np.maximum(ks, floor)
            p.kface[:, 0] = np.maximum(kf, floor)
        self.penalty_floor = floor

    def stable_penalty_floor(self, mass, node_dt, dt_ratio, target=0.5):
        """The largest floor [Pa/m] that leaves the explicit step as safe as it is.

        The floor is raised as long as :meth:`check_stability`'s worst ``k dt^2 / m`` stays at
        most ``max(worst without a floor, target x its central-difference limit)``: a soft
        layer's springs are stiffened up to the stiffness the step already accepts elsewhere
        (or to ``target`` of the limit), never beyond. Bisection on ``log(floor)`` to 0.1 %.
        The contact's floor is left as it was.

        Parameters
        ----------
        mass : ndarray (nn,)
            The run's lumped node masses [kg] (mass scaled where the run is).
        node_dt : ndarray (nn,)
            Each node's step [s] (a subcycled tire's nodes: the substep).
        dt_ratio : float
            The run's step over its critical step (its safety factor), in (0, 1).
        target : float
            Fraction of the central-difference limit ``4 (1 - dt_ratio^2)`` the floor may
            bring the worst ratio to, in (0, 1].

        Returns
        -------
        float
            The floor [Pa/m] (0 when none is possible).
        """
        target = check_finite("target", target)
        if not 0.0 < target <= 1.0:
            raise KimaValueError("target", f"must be in (0, 1], got {target}")
        keep = self.penalty_floor

        def worst(floor):
            self.set_penalty_floor(floor)
            return self.check_stability(dt_ratio, 1.0, mass=mass, node_dt=node_dt, limit=1e300)

        try:
            r0, lim = worst(0.0)
            allowed = max(r0, target * 4.0 * (1.0 - dt_ratio * dt_ratio))
            hi = max(float(max(ks.max(), kf.max())) for ks, kf in self._layers)   # the stiffest layer
            if worst(hi)[0] <= allowed:
                lo = hi
                for _ in range(200):
                    hi *= 2.0
                    if worst(hi)[0] > allowed:
                        break
                    lo = hi
                else:                       # no spring ever limits it: nothing in contact has mass
                    raise KimaValueError("mass", "no floor limits the contact's springs: the surface "
                                         "nodes need masses > 0")
            else:
                if worst(1e-6 * hi)[0] > allowed:
                    return 0.0
                lo = 1e-6 * hi
            while hi / lo > 1.001:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if worst(mid)[0] <= allowed else (lo, mid)
            return lo
        finally:
            self.set_penalty_floor(keep)

    def penalty_stiffness(self):
        """Largest ``k_n`` each slave node of each pass can get [N/m] (list of arrays)."""
        return [self.factor * p.kslave[:, 0] * np.minimum(p.kslave[:, 1], p.kface[:, 0].max())
                for p in self.passes]

    def check_stability(self, dt, dt_crit, mass=None, node_dt=None, limit=None):
        """Refuse a penalty that would make the explicit step unstable.

        A slave node feels ``k_n`` of its own spring; a master node up to the sum of the
        springs of the slaves on its faces, bounded by ``k_n`` per unit slave area times its
        own face-area share. Both must satisfy ``max(k_n, k_t) dt^2 / m <= 4 (1 - (dt /
        dt_crit)^2)`` (as :meth:`RigidContact.check_stability`). Two passes add up on a node
        that is slave in one and master in the other. Raises :class:`KimaValueError`
        (``penalty_factor``); returns the worst ratio and the limit.

        ``mass`` (nn,) [kg] replaces the masses given at construction (e.g. the mass-scaled
        ones of the run); ``node_dt`` (nn,) [s] is each node's own step where the parts of
        the model step differently (a subcycled tire: its nodes take the substep; the
        limit is that of the ratio ``dt / dt_crit``, the same safety factor for both);
        ``limit`` replaces the central-difference limit of ``k dt^2 / m`` (e.g. a stricter one).
        """
        m = self.mass if mass is None else np.asarray(mass, dtype=float).reshape(-1)
        if m is None:
            raise KimaValueError("mass", "the stability check needs the node masses")
        kmax = np.zeros(m.size)
        kf = max(self.ratio, 1.0)
        for p, kn in zip(self.passes, self.penalty_stiffness()):
            np.add.at(kmax, p.slaves, kf * kn)
            # master side: the slaves on a node's faces cover about its own face-area share
            per_area = kf * self.factor * np.minimum(p.kslave[:, 1].max(), p.kface[:, 0])
            A = _quad_area(self._X[p.faces])
            np.add.at(kmax, p.faces.ravel(), np.repeat(per_area * A / 4.0, 4))
        ratio, lim = _spring_ratio(kmax, m, dt, dt_crit)
        limit = lim if limit is None else float(limit)
        if node_dt is not None:
            hn = np.asarray(node_dt, dtype=float).reshape(-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(m > 0, kmax * hn * hn / m, 0.0)
        worst = int(np.argmax(ratio))
        if ratio[worst] > limit:
            step = dt if node_dt is None else float(hn[worst])
            raise KimaValueError(
                "penalty_factor", f"surface contact spring too stiff for dt = {step:.3e} s at node {worst}: "
                f"k dt^2/m = {ratio[worst]:.3g} > {limit:.3g}; lower the penalty factor")
        return float(ratio.max()), limit

    #: Run :meth:`apply` through the fused kernel :func:`solver.fe.substep.surface_step` (one
    #: compiled call after the search; bit-identical to the NumPy path, which ``False`` runs).
    #: Passes of :data:`PARALLEL_MIN_NODES` slaves or more always take the NumPy path (parallel kernel).
    FUSED = True

    def _needs_search(self, x):
        if self._x_search is None or self.calls % self.search_every == 0:
            return True
        if self.FUSED:
            from .substep import moved_beyond
            return bool(moved_beyond(x, self.nodes, self._x_search, (0.5 * self.margin) ** 2))
        dx = x[self.nodes] - self._x_search
        return float(np.max(np.einsum("ij,ij->i", dx, dx))) > (0.5 * self.margin) ** 2

    def _apply_fused(self, x, v, f, h):
        """The force and bookkeeping part of :meth:`apply` in one compiled call."""
        from .substep import surface_step
        if self._fused is None:
            self._fused = dict(nodes=np.ascontiguousarray(self.nodes), prev=(self._f_prev, np.zeros_like(self._f_prev),
                               np.zeros(1)), buf=np.zeros(3 * self.nodes.size), acc=np.zeros(9))
        fz = self._fused
        if self._x_prev is not None and fz["prev"][2][0] <= 0.0:      # switched from the NumPy path
            fz["prev"][1][:] = self._x_prev
            fz["prev"][2][0] = 1.0
        par = self._par
        par[0], par[1], par[2], par[3] = self.factor, self.ratio, self.mu, h
        passes = tuple((p.slaves, p.faces, p.ptr, p.cand, p.kslave, p.kface, p.ft, p.out) for p in self.passes)
        acc = fz["acc"]
        acc[3] = self.friction
        surface_step(x, v, passes, par, fz["nodes"], self._f, f, fz["prev"], fz["buf"], self._res, acc)
        self.work += acc[8]
        self.friction = float(acc[3])
        self.elastic = float(acc[4])
        self.force[:] = acc[:3]
        self.normal_force = float(acc[5])
        self.max_penetration = float(acc[6])
        self.n_contact = int(acc[7])
        self._x_prev = fz["prev"][1]

    def apply(self, t, dt, x, v, f):
        """Add the contact forces at ``t`` to ``f`` (both surfaces; they sum to zero).

        ``v`` are the velocities of the interval that ended at ``t``: the friction spring
        is loaded with the relative slip over that interval, ``h = t - t_prev``."""
        t = float(t)
        if not math.isfinite(t) or t < self.t:
            raise KimaValueError("t", f"time must be finite and not go backwards: {t} s after {self.t} s")
        h = t - self.t if self.calls else 0.0
        if self._needs_search(x):
            for p in self.passes:
                p.search(x, self.margin)
            self._x_search = x[self.nodes].copy()
            self.searches += 1
        if self.FUSED and all(p.slaves.size < PARALLEL_MIN_NODES for p in self.passes):
            self._apply_fused(x, v, f, h)
            self.t = t
            self.calls += 1
            return
        if self._fused is not None and self._x_prev is not None:
            self._x_prev = self._x_prev.copy()          # leave the fused path's buffer
            self._fused["prev"][2][0] = 0.0
        par = self._par
        par[0], par[1], par[2], par[3] = self.factor, self.ratio, self.mu, h
        F = self._f
        F[self.nodes] = 0.0
        res = self._res
        fa = np.zeros(3)
        elastic = 0.0
        fn = 0.0
        pen = 0.0
        nc = 0
        for k, p in enumerate(self.passes):
            kernel = surface_contact_array if p.slaves.size >= PARALLEL_MIN_NODES else surface_contact_array_serial
            kernel(x, v, p.slaves, p.faces, p.ptr, p.cand, p.kslave, p.kface, par, p.ft, p.out)
            _surface_scatter(p.slaves, p.faces, p.out, F, res)
            fa += res[:3] if k == 0 else -res[:3]      # pass 2's slaves are surface b
            self.friction += res[3]
            elastic += res[4]
            fn += res[5]
            pen = max(pen, res[6])
            nc += int(res[7])
        fnow = F[self.nodes]
        f[self.nodes] += fnow
        if self._x_prev is not None:
            # work of the contact forces on the nodes (trapezoidal, as the engine's external work)
            self.work += 0.5 * float(np.sum((self._f_prev + fnow) * (x[self.nodes] - self._x_prev)))
        self._x_prev = x[self.nodes].copy()
        self._f_prev[:] = fnow
        self.elastic = elastic
        self.force[:] = fa
        self.normal_force = fn
        self.max_penetration = pen
        self.n_contact = nc
        self.t = t
        self.calls += 1

    def energy(self):
        """Energies [J]: ``<name>_work`` (of the contact forces on the nodes, so part of the
        engine's external work; ``= -(friction + elastic)`` to the time-discretisation error),
        ``<name>_friction`` (dissipated), ``<name>_elastic`` (stored in the penalty springs now)."""
        n = self.name
        return {f"{n}_work": self.work, f"{n}_friction": self.friction, f"{n}_elastic": self.elastic}

    def history(self):
        """Current values: the force of surface b on surface a [N], the summed normal force [N],
        the largest penetration [m] and the number of slaves in contact."""
        n = self.name
        return {f"{n}_F_x_N": float(self.force[0]), f"{n}_F_y_N": float(self.force[1]),
                f"{n}_F_z_N": float(self.force[2]), f"{n}_F_n_N": self.normal_force,
                f"{n}_penetration_m": self.max_penetration, f"{n}_n_contact": float(self.n_contact)}
