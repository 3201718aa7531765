"""Rigid-body penalty contact with Coulomb friction (solver/fe/contact.py), standalone.

The node clouds here are free point masses (no elements), integrated with the same
central differences as the FE engine, so every result has a closed form: a mass dropped on
a plane, a block sliding with Coulomb friction (deceleration mu g), sticking below the
friction limit, the moment of a couple, a cylinder pressing nodes radially.
"""

import math

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe.contact import (BoxFrame, Motion, Plate, RigidBody, RigidContact, Wheel,
                               node_penalty_stiffness, penetration, surface_faces)
from solver.model import Tire

G = 9.81
FLOOR = (math.pi, 0.0, 0.0)        # a plate turned upside down: its face is a floor at z = 0


def integrate(contact, x, m, v, dt, steps, gravity=G, fext=None, fixed=None, every=None, t0=0.0):
    """Central differences on free point masses; returns positions/velocities (and a trace)."""
    x = x.copy()
    v = v.copy()
    work_soil = 0.0
    trace = []
    for n in range(steps):
        f = np.zeros_like(x)
        f[:, 2] -= m * gravity
        if fext is not None:
            f += fext
        fc = np.zeros_like(x)
        contact.apply(t0 + n * dt, dt, x, v, fc)
        f += fc
        a = f / m[:, None]
        if fixed is not None:
            a[fixed] = 0.0
        v += dt * a
        work_soil += float(np.sum(fc * v)) * dt
        x += dt * v
        if every and n % every == 0:
            trace.append((n * dt, x.copy(), v.copy()))
    return x, v, work_soil, trace


def floor_contact(nodes_n, kn, mass=None, damping=0.0, mu=0.6):
    floor = RigidBody("floor", Plate(10.0, 10.0, 0.5), (0, 0, 0), rotation=FLOOR)
    return RigidContact([floor], np.arange(nodes_n), kn, mass=mass, mu=mu, damping_ratio=damping)


def test_penetration_of_the_shapes():
    plate = Plate(0.28, 0.1, 0.05).record()
    assert penetration(plate, 0.1, 0.04, 0.003) == (0.003, 0.0, 0.0, -1.0)
    assert penetration(plate, 0.15, 0.0, 0.003)[0] <= 0.0          # beside the plate
    assert penetration(plate, 0.0, 0.0, -0.001)[0] <= 0.0          # below the face
    frame = BoxFrame(0.2, 0.1, 0.05, wall=0.02).record()
    d, n0, n1, n2 = penetration(frame, 0.105, 0.0, 0.01)
    assert d == pytest.approx(0.005) and (n0, n1, n2) == (-1.0, 0.0, 0.0)
    d, n0, n1, n2 = penetration(frame, -0.103, -0.054, 0.01)        # corner block: both walls
    assert d == pytest.approx(math.hypot(0.003, 0.004))
    assert (n0, n1) == pytest.approx((0.6, 0.8))
    assert penetration(frame, 0.0, 0.0, 0.01)[0] <= 0.0            # inside the opening
    wheel = Wheel(0.5, 0.3).record()
    d, n0, n1, n2 = penetration(wheel, 0.3, 0.02, -0.3)
    rho = math.hypot(0.3, 0.3)
    assert d == pytest.approx(0.5 - rho) and (n0, n2) == pytest.approx((0.3 / rho, -0.3 / rho))
    d, n0, n1, n2 = penetration(wheel, 0.0, 0.149, -0.2)           # nearest exit: the side face
    assert d == pytest.approx(0.001) and n1 == 1.0


def test_lugs_push_out_through_the_nearest_face():
    r, hl, wl = 0.5, 0.03, 0.04
    w = Wheel(r, 0.3, lugs=4, lug_height=hl, lug_width=wl, phase=-math.pi / 2).record()
    d, n0, n1, n2 = penetration(w, 0.0, 0.0, -(r + 0.02))           # near the lug top
    assert d == pytest.approx(0.01) and (n0, n1, n2) == pytest.approx((0.0, 0.0, -1.0))
    d, n0, n1, n2 = penetration(w, 0.018, 0.0, -(r + 0.005))        # near the flank
    th = math.atan2(-(r + 0.005), 0.018) + math.pi / 2
    assert d == pytest.approx(0.02 - r * th, rel=1e-9)
    assert n0 == pytest.approx(math.cos(th), abs=1e-12) and n0 > 0.99
    assert penetration(w, 0.03, 0.0, -(r + 0.005))[0] <= 0.0         # between lugs
    assert penetration(w, -(r + 0.02), 0.0, 0.0)[0] > 0.0           # the next lug (4 lugs)
    # a chevron-free angled bar: at eta the centre line is shifted by eta tan(angle)
    a = math.radians(30)
    wa = Wheel(r, 0.3, lugs=4, lug_height=hl, lug_width=wl, lug_angle=a, phase=-math.pi / 2).record()
    eta = 0.1
    th = -math.pi / 2 + eta * math.tan(a) / r
    x, z = (r + 0.01) * math.cos(th), (r + 0.01) * math.sin(th)
    assert penetration(wa, x, eta, z)[0] == pytest.approx(0.02)
    assert penetration(wa, x, -eta, z)[0] <= 0.0


def test_dropped_mass_bounces_back_and_rests_on_the_plane():
    m = np.array([2.0])
    k = 2.0e5
    h = 0.05
    dt = 0.05 * math.sqrt(m[0] / k)
    c = floor_contact(1, k)
    x0 = np.array([[0.3, -0.2, h]])
    steps = int(2.2 * math.sqrt(2 * h / G) / dt)
    x, v, _, trace = integrate(c, x0, m, np.zeros((1, 3)), dt, steps, every=1)
    z = np.array([p[1][0, 2] for p in trace])
    # deepest penetration: m g (h + d) = k d^2 / 2
    d_max = (m[0] * G + math.sqrt((m[0] * G) ** 2 + 2 * k * m[0] * G * h)) / k
    assert -z.min() == pytest.approx(d_max, rel=0.01)
    # elastic bounce: back up to the drop height
    after = z[np.argmin(z):]
    assert after.max() == pytest.approx(h, rel=0.01)
    # with contact damping it comes to rest at the static penetration m g / k; the damper
    # sees the half-step-old velocity, so its dissipation is exact to O(omega dt)
    c = floor_contact(1, k, mass=m, damping=0.5)
    x, v, _, _ = integrate(c, x0, m, np.zeros((1, 3)), dt / 5, 10 * steps)
    assert -x[0, 2] == pytest.approx(m[0] * G / k, rel=1e-3)
    assert c.bodies[0].force[2] == pytest.approx(-m[0] * G, rel=1e-3)   # the floor is pushed down
    assert c.energy()["contact_damping"] == pytest.approx(m[0] * G * (h + m[0] * G / k)
                                                          - 0.5 * m[0] ** 2 * G ** 2 / k, rel=0.01)


def test_block_sliding_with_coulomb_friction_decelerates_at_mu_g():
    n, mu, v0 = 4, 0.6, 1.5
    m = np.full(n, 0.5)
    k = 1e6
    dt = 0.05 * math.sqrt(m[0] / k)
    x0 = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], float)
    x0[:, 2] = -m * G / k                          # resting at the static penetration
    v = np.zeros((n, 3))
    v[:, 0] = v0
    c = floor_contact(n, k, mu=mu)
    t_stop = v0 / (mu * G)
    steps = int(0.5 * t_stop / dt)
    x, vh, work_soil, _ = integrate(c, x0, m, v, dt, steps)
    t = steps * dt
    assert vh[:, 0] == pytest.approx(v0 - mu * G * t, rel=2e-3)
    assert c.bodies[0].force[0] == pytest.approx(n * mu * m[0] * G, rel=2e-3)   # drag on the floor
    x, vh, work_soil2, _ = integrate(c, x, m, vh, dt, int(0.7 * t_stop / dt), t0=steps * dt)
    assert np.abs(vh[:, 0]).max() < 0.02 * v0
    assert x[:, 0] - x0[:, 0] == pytest.approx(v0 ** 2 / (2 * mu * G), rel=0.01)
    e = c.energy()
    assert e["contact_friction"] == pytest.approx(0.5 * m.sum() * v0 ** 2, rel=0.01)
    # the held floor does no work; soil work + friction + stored spring energy = 0
    assert abs(e["contact_work"]) < 1e-12
    assert work_soil + work_soil2 + e["contact_friction"] + e["contact_elastic"] == pytest.approx(
        0.0, abs=2e-3 * e["contact_friction"])


@pytest.mark.parametrize("ratio", [0.4, 2.0])
def test_stick_below_the_friction_limit_slip_above(ratio):
    mu, k = 0.6, 1e6
    m = np.array([1.0])
    dt = 0.05 * math.sqrt(m[0] / k)
    F = ratio * mu * m[0] * G
    fext = np.array([[F, 0.0, 0.0]])
    x0 = np.array([[0.0, 0.0, -m[0] * G / k]])
    c = floor_contact(1, k, mu=mu)
    steps = 4000
    x, v, _, trace = integrate(c, x0, m, np.zeros((1, 3)), dt, steps, fext=fext, every=10)
    if ratio < 1:
        xs = np.array([p[1][0, 0] for p in trace])
        assert xs.max() <= 2 * F / k * 1.02          # elastic stick spring only: F/k +- F/k
        assert c.energy()["contact_friction"] == 0.0
    else:
        t = steps * dt
        assert v[0, 0] == pytest.approx((F - mu * m[0] * G) / m[0] * t, rel=0.01)


def test_couple_of_a_rotating_plate_on_a_ring_of_nodes():
    n, a, d, k, mu = 12, 0.05, 1e-3, 1e6, 0.6
    ang = 2 * np.pi * np.arange(n) / n
    x = np.stack([a * np.cos(ang), a * np.sin(ang), np.full(n, d)], axis=1)
    plate = RigidBody("plate", Plate(0.2, 0.2), (0, 0, 0), motion=Motion(velocity=(0, 0, 0, 0, 0, 2.0)))
    c = RigidContact([plate], np.arange(n), k, mu=mu)
    for s in range(200):
        f = np.zeros_like(x)
        c.apply(s * 1e-4, 1e-4, x, np.zeros_like(x), f)   # nodes held, the plate turns
    F = plate.force
    assert F[2] == pytest.approx(n * k * d, rel=1e-3)            # soil pushes the plate up
    assert np.abs(F[:2]).max() < 1e-6 * F[2]                     # a pure couple
    # at full slip: M_z = -n mu k d a (opposes the rotation); about x, y nothing
    assert F[5] == pytest.approx(-n * mu * k * d * a, rel=5e-3)
    assert np.abs(F[3:5]).max() < 1e-6 * abs(F[5])
    # the moment of an off-centre node about the plate centre: r x F
    one = RigidContact([RigidBody("p", Plate(0.2, 0.2), (0, 0, 0))], [0], k)
    one.apply(0.0, 1e-4, np.array([[0.07, 0.0, d]]), np.zeros((1, 3)), np.zeros((1, 3)))
    assert one.bodies[0].force[4] == pytest.approx(-0.07 * k * d)
    h = c.history()
    assert h["plate_M_z_Nm"][-1] == F[5] and h["time_s"][0] == 0.0


def test_cylinder_presses_nodes_radially_and_its_spin_is_resisted():
    tire = Tire.bridgestone_10_00_20()
    r = tire.r
    wheel = Wheel.from_tire(tire)
    assert (wheel.radius, wheel.width) == (0.531, 0.28)
    # a ring of nodes inside the tread: radial forces, no net force or moment
    n, rho = 16, r - 2e-3
    ang = 2 * np.pi * (np.arange(n) + 0.3) / n
    ring = np.stack([rho * np.cos(ang), np.zeros(n), rho * np.sin(ang)], axis=1)
    b = RigidBody("wheel", wheel, (0, 0, 0))
    c = RigidContact([b], np.arange(n), 1e6)
    f = np.zeros_like(ring)
    c.apply(0.0, 1e-4, ring, np.zeros_like(ring), f)
    radial = np.einsum("ij,ij->i", f, ring) / rho
    assert radial == pytest.approx(np.full(n, 1e6 * 2e-3))
    assert np.abs(b.force).max() < 1e-9
    # a bed of nodes under a wheel sunk 20 mm: F_z = sum k (r - rho_i); spin at full slip
    xs = np.linspace(-0.2, 0.2, 41)
    bed = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    zc = r - 0.02
    spin = RigidBody("wheel", wheel, (0, 0, zc), motion=Motion(velocity=(0, 0, 0, 0, 10.0, 0)))
    c = RigidContact([spin], np.arange(xs.size), 1e6, mu=0.6)
    for s in range(1000):
        c.apply(s * 1e-5, 1e-5, bed, np.zeros_like(bed), np.zeros_like(bed))
    # the wheel turned by 0.1 rad: the cylinder is axisymmetric, same normal forces
    dist = np.hypot(xs, zc)
    pen = np.clip(r - dist, 0, None)
    assert spin.force[2] == pytest.approx(1e6 * np.sum(pen * zc / dist), rel=1e-6)
    # full slip: each node pulls the tread with mu f_n along the tangent, lever rho_i
    assert spin.force[4] == pytest.approx(-0.6 * 1e6 * np.sum(pen * dist), rel=1e-3)
    e = c.energy()
    initial = 0.5 * 1e6 * np.sum(pen ** 2)          # the bed starts pressed in: no work for that
    assert e["contact_work"] == pytest.approx(e["contact_friction"] + e["contact_elastic"] - initial, rel=1e-3)


def test_force_controlled_wheel_sticks_below_and_spins_above_the_traction_limit():
    r, k, mu = 0.5, 1e6, 0.6
    xs = np.linspace(-0.1, 0.1, 21)
    bed = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    zc = r - 0.005
    pen = np.clip(r - np.hypot(xs, zc), 0, None)
    limit = mu * k * np.sum(pen * np.hypot(xs, zc))
    for ratio, spins in ((0.5, False), (1.5, True)):
        mot = Motion(free=("ry",), inertia=(1.0, 1.0, 1.0), load=(0, 0, 0, 0, ratio * limit, 0))
        w = RigidBody("w", Wheel(r, 0.3), (0, 0, zc), motion=mot)
        c = RigidContact([w], np.arange(xs.size), k, mu=mu)
        dt = 2e-5
        for s in range(2000):
            c.apply(s * dt, dt, bed, np.zeros_like(bed), np.zeros_like(bed))
            if s == 999:
                w_half = w.w[1]
        if spins:    # once all nodes slip: alpha = (T - T_friction) / I
            assert w.force[4] == pytest.approx(-limit, rel=1e-6)
            assert (w.w[1] - w_half) / (1000 * dt) == pytest.approx((ratio - 1.0) * limit, rel=1e-3)
        else:        # held by the tangential springs (the lightly loaded edge nodes may slip):
            # the rotation stays of the order of the elastic T / sum(k_t rho^2), no spin-up
            elastic = ratio * limit / (k * np.sum((pen > 0) * (xs ** 2 + zc ** 2)))
            assert abs(w.rotation_angle[1]) < 3 * elastic
            free = 0.5 * ratio * limit * (2000 * dt) ** 2        # the angle without friction
            assert abs(w.rotation_angle[1]) < 1e-3 * free


def test_force_controlled_plate_settles_under_its_weight():
    n = 25
    g = np.linspace(-0.04, 0.04, 5)
    X = np.array([[a, b, 0.0] for a in g for b in g])
    M, k = 5.0, 2e5
    mot = Motion(free=("z",), mass=M, load=(0, 0, -M * G, 0, 0, 0))
    plate = RigidBody("plate", Plate(0.1, 0.1), (0, 0, 0.002), motion=mot)
    m = np.full(n, 1.0)        # the nodes are held; their mass sets the contact damping only
    c = RigidContact([plate], np.arange(n), k, mass=m, damping_ratio=0.3)
    dt = 0.1 / math.sqrt(n * k / M)
    for s in range(3000):
        c.apply(s * dt, dt, X, np.zeros_like(X), np.zeros_like(X))   # nodes held (a rigid bed)
    assert plate.force[2] == pytest.approx(M * G, rel=1e-3)
    assert plate.c[2] == pytest.approx(-M * G / (n * k), rel=2e-3)


def test_box_frame_pushes_a_column_of_nodes():
    v, dt, steps = 0.1, 1e-4, 300
    frame = RigidBody("upper", BoxFrame(0.1, 0.1, 0.05), (0, 0, 0), motion=Motion(velocity=(v, 0, 0, 0, 0, 0)))
    X = np.array([[-0.048, 0.0, 0.02], [0.0, 0.0, 0.02], [-0.048, 0.0, 0.08]])   # the last above it
    c = RigidContact([frame], np.arange(3), 1e6)
    for s in range(steps):
        f = np.zeros_like(X)
        c.apply(s * dt, dt, X, np.zeros_like(X), f)
    # at the last call the trailing wall face is at x = -0.05 + v (steps - 1) dt
    pen = -0.05 + v * (steps - 1) * dt + 0.048
    assert f[0].tolist() == pytest.approx([1e6 * pen, 0.0, 0.0])
    assert f[1].tolist() == [0.0, 0.0, 0.0] and f[2].tolist() == [0.0, 0.0, 0.0]
    assert frame.force[:3].tolist() == pytest.approx([-1e6 * pen, 0.0, 0.0])
    # moment about the frame's bottom centre: r x F with r_z = 0.02
    assert frame.force[4] == pytest.approx(0.02 * -1e6 * pen)


def test_surface_faces_and_penalty_stiffness_of_a_block():
    nx, ny, nz, h = 3, 2, 2, 0.01
    ii, jj, kk = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij")
    X = np.stack([ii.ravel() * h, jj.ravel() * h, kk.ravel() * 2 * h], axis=1)
    nid = np.arange(X.shape[0]).reshape(nx + 1, ny + 1, nz + 1)
    conn = np.array([[nid[i, j, k], nid[i + 1, j, k], nid[i + 1, j + 1, k], nid[i, j + 1, k],
                      nid[i, j, k + 1], nid[i + 1, j, k + 1], nid[i + 1, j + 1, k + 1], nid[i, j + 1, k + 1]]
                     for i in range(nx) for j in range(ny) for k in range(nz)])
    top = np.nonzero(np.isclose(X[:, 2], X[:, 2].max()))[0]
    faces, elems = surface_faces(conn, top)
    assert faces.shape == (nx * ny, 4)
    k = node_penalty_stiffness(X, conn, top, 60e6, 0.1)
    # total = factor M A / h over the surface; a corner node has a quarter face, an interior one four
    assert k.sum() == pytest.approx(0.1 * 60e6 * (nx * ny * h * h) / (2 * h))
    corner = np.argmin(np.linalg.norm(X[top] - X[top].min(axis=0), axis=1))
    assert k.max() == pytest.approx(4 * k[corner])


def test_bad_input_is_refused_naming_the_field():
    with pytest.raises(KimaValueError, match="width"):
        Plate(0.28, -0.1)
    with pytest.raises(KimaValueError, match="length"):
        Plate(float("nan"), 0.1)
    with pytest.raises(KimaValueError, match="lug_width"):
        Wheel(0.5, 0.3, lugs=40, lug_height=0.02, lug_width=0.1)
    with pytest.raises(KimaValueError, match="lugs"):
        Wheel(0.5, 0.3, lugs=2.5, lug_height=0.02, lug_width=0.01)
    with pytest.raises(KimaValueError, match="free"):
        Motion(free=("q",))
    with pytest.raises(KimaValueError, match="mass"):
        Motion(free=("z",))
    with pytest.raises(KimaValueError, match="velocity"):
        Motion(velocity=(0, 0, float("nan"), 0, 0, 0))
    with pytest.raises(KimaValueError, match="position"):
        RigidBody("p", Plate(0.1, 0.1), (0, float("inf"), 0))
    body = RigidBody("p", Plate(0.1, 0.1), (0, 0, 0))
    with pytest.raises(KimaValueError, match="mu"):
        RigidContact([body], [0], 1e6, mu=-0.1)
    c = RigidContact([body], [0], 1e6)
    c.apply(1.0, 1e-3, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(KimaValueError, match="t"):
        c.apply(0.5, 1e-3, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))   # back in time
    with pytest.raises(KimaValueError, match="bodies"):
        RigidContact([body, RigidBody("p", Plate(0.1, 0.1), (0, 0, 0))], [0], 1e6)
    c = RigidContact([body], [0], 1e6, mass=[1e-3])
    with pytest.raises(KimaValueError, match="penalty_factor"):
        c.check_stability(dt=1e-4, dt_crit=2e-4)       # k dt^2 / m = 10 > 3
    ratio, limit = c.check_stability(dt=1e-5, dt_crit=2e-5)
    assert ratio == pytest.approx(0.1) and limit == pytest.approx(3.0)


def test_energy_identity_of_a_plate_pressing_and_dragging_sprung_nodes():
    # nodes on ground springs (a soil stand-in) under a plate that sinks 2 mm and then
    # slides 5 mm sideways on an imposed displacement law: the body's work = the work
    # received by the nodes + friction + the energy stored in the contact springs
    g = np.linspace(-0.03, 0.03, 4)
    X = np.array([[a, b, 0.0] for a in g for b in g])
    n = X.shape[0]
    m = np.full(n, 0.05)
    ks, k = 2e5, 1e6

    def disp2(t):     # sink 2 mm in 10 ms, then slide 5 mm in x in the next 10 ms
        z = -0.002 * min(t, 0.01) / 0.01
        xx = 0.005 * min(max(t - 0.01, 0.0), 0.01) / 0.01
        return (xx, 0.0, z, 0.0, 0.0, 0.0)

    plate = RigidBody("plate", Plate(0.2, 0.2), (0, 0, 0.0), motion=Motion(displacement=disp2))
    c = RigidContact([plate], np.arange(n), k, mu=0.6)
    dt = 0.05 * math.sqrt(m[0] / (k + ks))
    steps = int(0.02 / dt)
    x, v = X.copy(), np.zeros_like(X)
    w_soil = 0.0
    for s in range(steps + 1):
        fc = np.zeros_like(x)
        c.apply(s * dt, dt, x, v, fc)
        f = fc - ks * (x - X)
        v += dt * f / m[:, None]
        if s:     # trapezoidal, as the engine's external work
            w_soil += 0.5 * float(np.sum((fc + fc_prev) * (x - x_prev)))
        x_prev, fc_prev = x.copy(), fc
        x += dt * v
    assert plate.c.tolist() == pytest.approx(list(disp2(steps * dt)[:3]), abs=1e-15)
    e = c.energy()
    assert e["contact_friction"] > 0.1 * e["contact_work"]           # it did slide
    assert e["contact_work"] == pytest.approx(w_soil + e["contact_friction"] + e["contact_elastic"],
                                              rel=2e-3)
    h = c.history()
    assert h["plate_z_m"][-1] == pytest.approx(-0.002) and h["time_s"][-1] == pytest.approx(steps * dt)
    assert h["plate_F_z_N"][-1] == pytest.approx(n * ks * 0.002 * k / (k + ks), rel=0.05)
