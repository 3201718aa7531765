"""A reduced deformable FE tire: a ring of hex elements, a rigid rim, follower inflation pressure.

The seed's FE tire (ch. 5.1) is a Bridgestone 10.00-20 bias tire of ~100 000 solid and shell
elements: tread and sidewall rubber (neo-Hookean, Table 5.3), belt and carcass plies as rubber
shells with embedded rebar cords (Table 5.4), a bead and a rigid rim (Table 5.5). This module
builds a *reduced* version of it for the explicit engine of :mod:`solver.fe.explicit`
(docs/fe_tire.md):

- **Geometry** (:class:`TireGeometry`): outer radius and width of seed Table 4.1 (0.531 m,
  0.28 m), the 20 in rim of the tire size (rim radius 0.254 m) and a rounded cross-section
  (a superellipse crown down to the widest point, an S-shaped lower sidewall down to the rim
  flange). The section is two hex layers thick: the outer layer is tread rubber on the crown
  and sidewall rubber on the sides, the inner layer is the cord-reinforced carcass.
- **Cords**: in the 3-D tire each carcass element is the cord-rubber material
  :func:`solver.fe.material.neo_hookean_cords` (the belt/carcass rubber of Table 5.3 with the
  plies of Table 5.4 smeared over the layer along their own +-alpha directions; the belts on the
  crown's outer carcass layer), one material row per element; the cords' stiffness carries the
  calibrated factor :meth:`TireSpec.cord_factor` and the tread is a homogenised lug layer
  (``TireSpec.tread_land_ratio``), both fitted to Table 5.10 (docs/fe_tire.md).
  ``TireSpec(cords="smeared")`` (and the slab) keep the isotropic neo-Hookean carcass layer,
  bounded by :func:`cord_membrane_stiffness` (``E A / S cos^4 alpha``).
- **Meshes** (:func:`tire_mesh`): ``kind="3d"`` sweeps the section about the axle (full ring
  or the half ring ``x >= 0`` with a symmetry plane; full width or the half ``y >= 0``);
  ``kind="slab"`` is the plane-strain ring in the x-z plane (one element layer of the tire
  width): there the sidewalls are an annulus of *equivalent sidewall* elements between the rim
  and the carcass ring (a radial elastic foundation; a plane-strain ring has no meridian).
- **Rim** (:class:`RimTie`): the bead nodes are tied by stiff penalty springs to a
  :class:`solver.fe.contact.RigidBody`, so the rim moves under an imposed motion or under
  force control (its :class:`~solver.fe.contact.Motion`) exactly like the contact bodies.
- **Inflation** (:class:`InflationPressure`): a follower load on the inner surface, every
  step ``f = -p A_current / 4`` to each node of each face; its work is part of the engine's
  external work (the energy balance) and is also counted by the provider.
- **Plate test** (:func:`plate_test`): inflate, then push a rigid plate (the contact module's
  penalty contact, tread nodes as the slave set) against the tire and record load against
  deflection, for comparison with the seed's Table 5.10 law ``F = a f^n`` (eqs. 5.16, 5.17).

SI units throughout (m, s, N, Pa, J).
"""

import math
from dataclasses import dataclass, replace

import numpy as np

from .._io import read_commented_csv
from .._jit import njit
from ..errors import KimaValueError
from ..model import check_finite
from .contact import Motion, Plate, RigidBody, RigidContact, node_penalty_stiffness
from .explicit import ExplicitSettings, FEModel, run
from .material import neo_hookean, neo_hookean_c10, neo_hookean_cords, wave_modulus
from .mesh import Mesh, graded_axis, hex_volumes
from .substep import tie_forces

__all__ = ["TireGeometry", "TireMesh", "TireSpec", "tire_mesh", "tire_materials", "cord_membrane_stiffness",
           "InflationPressure", "RimTie", "PlateTestResult", "plate_test", "seed_deflection",
           "seed_load", "lumped_mass", "stable_step", "inflate", "slab_ring_growth", "plot_plate_test",
           "write_plate_test", "register_tire", "plot_tire", "static_sinking", "SinkingResult",
           "seed_soil_sinkage", "plot_sinking", "ply_sets", "MASS_SCALING_3D", "RIM_RADIUS", "FOUNDATION_E_REF",
           "FOUNDATION_EXPONENT", "CORD_SCALE_REF", "CORD_EXPONENT", "TREAD_LAND_RATIO"]

#: Nominal rim radius of the 10.00-20 tire size (20 in rim) [m]; not a seed value.
RIM_RADIUS = 0.254
#: Slab calibration (docs/fe_tire.md): E_f = E_ref (p / p_ref)^m of the equivalent sidewall annulus,
#: E_ref at p_ref = 500 kPa, fitted to the seed's Table 5.10 at 30 kN (500 and 700 kPa).
FOUNDATION_E_REF = 3.6e6
FOUNDATION_EXPONENT = 1.31
FOUNDATION_P_REF = 500e3
#: 3-D calibration (docs/fe_tire.md): the cord factor kappa = kappa_ref (p / p_ref)^m on Table 5.4's
#: cord stiffness, kappa_ref at p_ref = 500 kPa, fitted to Table 5.10 at 500 and 700 kPa; and the
#: tread's land ratio (homogenised lug layer), fitted to the curvature of the Table 5.10 law.
CORD_SCALE_REF = 24.0
CORD_EXPONENT = 1.33
CORD_P_REF = 500e3
TREAD_LAND_RATIO = 0.4
#: Mass-scaling target step [s] of the 3-D plate test (quasi-static; the cord layers' step is ~1.5 us).
MASS_SCALING_3D = 1e-5


def _pos(name, value, zero_ok=False):
    v = check_finite(name, value)
    if v < 0.0 or (v == 0.0 and not zero_ok):
        raise KimaValueError(name, f"must be {'>= 0' if zero_ok else '> 0'}, got {value!r}")
    return v


# ---- seed data ------------------------------------------------------------------------------

def _material_rows():
    rows = {r["component"]: r for r in read_commented_csv("fe_tire_materials.csv")}
    for need in ("tread", "sidewall", "belt_carcass_rubber"):
        if need not in rows:
            raise KimaValueError("fe_tire_materials.csv", f"row {need!r} missing")
    return rows


def cord_membrane_stiffness(plies=("carcass",)):
    """Membrane stiffness of the cord plies of seed Table 5.4 [N/m].

    Each ply of cords of modulus ``E``, section ``A_R`` and spacing ``S`` at the angle
    ``alpha`` to the circumferential direction carries ``E A_R / S`` per unit width along
    its cords; with the cords taking axial strain only (no rubber shear coupling, no
    Poisson effect) its stiffness in a direction at ``beta`` to them is
    ``E A_R / S cos^4 beta``.

    Parameters
    ----------
    plies : sequence of str
        ``"carcass"`` (the four carcass plies, +-50 deg) and/or ``"belt"`` (the two belt
        plies, +-40 deg).

    Returns
    -------
    (float, float)
        Circumferential and meridional membrane stiffness [N/m] of the plies together.

    >>> c, m = cord_membrane_stiffness(("carcass",))
    >>> round(c / 1e3, 1), round(m / 1e3, 1)      # kN/m
    (113.9, 229.7)
    """
    rows = read_commented_csv("fe_tire_materials.csv")
    circ = merid = 0.0
    for p in plies:
        if p not in ("carcass", "belt"):
            raise KimaValueError("plies", f"must be 'carcass' or 'belt', got {p!r}")
    found = 0
    for r in rows:
        if r["kind"] != "rebar" or not any(r["component"].startswith(p) for p in plies):
            continue
        E = float(r["youngs_MPa"]) * 1e6
        A = float(r["rebar_area_mm2"]) * 1e-6
        S = float(r["rebar_spacing_mm"]) * 1e-3
        a = math.radians(float(r["rebar_angle_deg"]))
        k = E * A / S
        circ += k * math.cos(a) ** 4
        merid += k * math.sin(a) ** 4
        found += 1
    if not found:
        raise KimaValueError("plies", f"no rebar rows for {plies}")
    return circ, merid


def ply_sets():
    """The cord plies of seed Table 5.4 by set: ``{"carcass"|"belt": (plies, k, rho_c, phi)}``
    with the number of plies, one ply's ``E A_R / S`` [N/m], the cord density [kg/m^3] and one
    ply's cord volume per unit area ``A_R / S`` [m]."""
    out = {}
    for r in read_commented_csv("fe_tire_materials.csv"):
        if r["kind"] != "rebar":
            continue
        key = "belt" if r["component"].startswith("belt") else "carcass"
        A = float(r["rebar_area_mm2"]) * 1e-6
        S = float(r["rebar_spacing_mm"]) * 1e-3
        n, k, rho, phi = out.get(key, (0, 0.0, 0.0, 0.0))
        out[key] = (n + 1, float(r["youngs_MPa"]) * 1e6 * A / S, float(r["density_kg_m3"]), A / S)
    if set(out) != {"carcass", "belt"}:
        raise KimaValueError("fe_tire_materials.csv", "needs the belt and carcass cord rows (Table 5.4)")
    return out


def seed_load(deflection, inflation):
    """Wheel load [N] of the seed's FE tire at a deflection [m], Table 5.10 (eqs. 5.16, 5.17).

    ``F [kN] = a f[mm]^n`` with (a, n) = (0.378, 1.405) at 500 kPa and (0.434, 1.506) at
    700 kPa (read from ``sinkage_power_laws.csv``).

    >>> round(seed_load(0.02, 500e3) / 1e3, 2)
    25.44
    """
    a, n = _law(inflation)
    d = _pos("deflection", deflection, zero_ok=True)
    return a * (d * 1e3) ** n * 1e3          # seed eqs. 5.16 / 5.17


def seed_deflection(load, inflation):
    """Tire deflection [m] of the seed's FE tire under a wheel load [N] (Table 5.10).

    >>> round(seed_deflection(30e3, 700e3) * 1e3, 2)
    16.65
    """
    a, n = _law(inflation)
    F = _pos("load", load, zero_ok=True)
    return (F / 1e3 / a) ** (1.0 / n) * 1e-3   # seed eqs. 5.16 / 5.17 solved for f


def _law(inflation, x="tire_deflection"):
    """(a [kN/mm^n], n) of a Table 5.10 law (``x``: ``tire_deflection`` or ``soil_sinkage``)."""
    p = check_finite("inflation", inflation)
    laws = {}
    for r in read_commented_csv("sinkage_power_laws.csv"):
        if r["source"] == "fe_table_5.10" and r["x"] == x:
            laws[float(r["inflation_kPa"]) * 1e3] = (float(r["a"]), float(r["n"]))
    key = min(laws, key=lambda q: abs(q - p))
    if abs(key - p) > 1.0:
        raise KimaValueError("inflation", f"the seed's {x} law (Table 5.10) exists at {sorted(laws)} Pa "
                                          f"only, got {inflation}")
    return laws[key]


# ---- geometry and meshes --------------------------------------------------------------------

@dataclass(frozen=True)
class TireGeometry:
    """Reduced tire geometry [m] (docs/fe_tire.md).

    Attributes
    ----------
    outer_radius, width : float
        Unloaded outer radius and section width (seed Table 4.1: 0.531 m, 0.28 m).
    rim_radius : float
        Rim seat radius (20 in rim: 0.254 m).
    bead_half_width : float
        Half the distance between the beads at the rim flange (7.5 in rim: 0.095 m).
    flange_height : float
        Height of the rim flange above the seat, where the sidewall leaves the rim.
    max_width_height : float
        Radius of the widest point of the section, as a fraction of the section height
        above the flange.
    crown_exponent : float
        Superellipse exponent of the upper section (2: an ellipse; larger: a flatter crown).
    tread_thickness : float
        Outer (tread rubber) layer on the crown, including the lug depth averaged over the
        pattern.
    sidewall_thickness : float
        Outer (sidewall rubber) layer on the sides.
    carcass_thickness : float
        Inner layer: the carcass (and, on the crown, the belts) with their cords.
    crown_half_width : float
        Half width of the crown (tread) zone.
    side_carcass_thickness : float, optional
        Carcass layer of the sidewalls (default: ``carcass_thickness``).
    """

    outer_radius: float = 0.531
    width: float = 0.28
    rim_radius: float = RIM_RADIUS
    bead_half_width: float = 0.095
    flange_height: float = 0.03
    max_width_height: float = 0.45
    crown_exponent: float = 3.0
    tread_thickness: float = 0.025
    sidewall_thickness: float = 0.008
    carcass_thickness: float = 0.008
    crown_half_width: float = 0.09
    side_carcass_thickness: float = None

    @property
    def side_carcass(self):
        """Carcass thickness of the sidewalls [m] (``side_carcass_thickness``, default the crown's)."""
        return self.carcass_thickness if self.side_carcass_thickness is None else self.side_carcass_thickness

    def validate(self):
        for f in ("outer_radius", "width", "rim_radius", "bead_half_width", "flange_height",
                  "tread_thickness", "sidewall_thickness", "carcass_thickness", "crown_half_width"):
            _pos(f, getattr(self, f))
        if self.side_carcass_thickness is not None:
            _pos("side_carcass_thickness", self.side_carcass_thickness)
        if not 0.1 < self.max_width_height < 0.9:
            raise KimaValueError("max_width_height", f"must be in (0.1, 0.9), got {self.max_width_height}")
        if not 1.5 <= self.crown_exponent <= 6.0:
            raise KimaValueError("crown_exponent", f"must be in [1.5, 6], got {self.crown_exponent}")
        if self.rim_radius + self.flange_height >= self.outer_radius - self.tread_thickness - self.carcass_thickness:
            raise KimaValueError("rim_radius", "the rim reaches into the crown")
        if not self.bead_half_width < 0.5 * self.width:
            raise KimaValueError("bead_half_width", "must be < width / 2")
        if not self.crown_half_width < 0.5 * self.width:
            raise KimaValueError("crown_half_width", "must be < width / 2")
        return self


def section_contour(geo, n_path, dense=2000):
    """Outer contour of the half section ``y >= 0`` from the crown centre to the rim flange.

    Parameters
    ----------
    geo : TireGeometry
    n_path : int
        Number of elements along the contour.

    Returns
    -------
    (y, rho, ny, nrho) : ndarrays (n_path + 1,)
        Points [m] (``rho`` the distance from the axle) and the unit outward normal.
    """
    g = geo
    a = 0.5 * g.width
    rb = g.rim_radius + g.flange_height
    rho_m = rb + g.max_width_height * (g.outer_radius - rb)
    c = g.outer_radius - rho_m
    m = g.crown_exponent
    # upper part: superellipse quadrant (crown centre -> widest point, vertical tangent there)
    phi = np.linspace(0.0, 0.5 * np.pi, dense)
    yu = a * np.sin(phi) ** (2.0 / m)
    ru = rho_m + c * np.cos(phi) ** (2.0 / m)
    # lower part: S-curve with vertical tangents at both ends (widest point -> flange)
    u = np.linspace(1.0, 0.0, dense)[1:]
    yl = g.bead_half_width + (a - g.bead_half_width) * (3 * u ** 2 - 2 * u ** 3)
    rl = rb + u * (rho_m - rb)
    y = np.concatenate([yu, yl])
    r = np.concatenate([ru, rl])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(y), np.diff(r)))])
    st = np.linspace(0.0, s[-1], n_path + 1)
    yp, rp = np.interp(st, s, y), np.interp(st, s, r)
    # tangent by central differences on the dense curve, normal = tangent turned outwards
    ty, tr = np.gradient(y, s), np.gradient(r, s)
    ty, tr = np.interp(st, s, ty), np.interp(st, s, tr)
    nrm = np.hypot(ty, tr)
    ny, nr = -tr / nrm, ty / nrm                 # outward: +rho at the crown, +y at the side
    ny[0], nr[0] = 0.0, 1.0
    return yp, rp, ny, nr


@dataclass
class TireMesh:
    """A tire mesh with its sets (:func:`tire_mesh`).

    Attributes
    ----------
    mesh : Mesh
        Elements and node sets: ``rim`` (nodes tied to the rim), ``tread`` (outer crown
        surface), ``outer`` (the whole outer surface but the rim nodes: the plate test's contact
        slave set; the slab: the tread), ``inner`` (the pressurised surface), ``sym_x``
        (nodes on the plane x = 0 of a half ring), ``sym_y`` (nodes on y = 0 of a half width).
    inner_faces : ndarray (nf, 4) int64
        Pressurised faces, node order such that ``0.5 (x2 - x0) x (x3 - x1)`` points out of
        the solid into the cavity.
    kind : str
        ``"3d"`` or ``"slab"``.
    factor : float
        Multiplier from the modelled part to the whole tire (symmetry, slab thickness).
    geometry : TireGeometry
    materials : list
        Material of each ``elem_mat`` index (see :func:`tire_materials`).
    """

    mesh: Mesh
    inner_faces: np.ndarray
    kind: str
    factor: float
    geometry: TireGeometry
    materials: list
    half_ring: bool
    half_width: bool


@dataclass(frozen=True)
class TireSpec:
    """Materials of the reduced tire (the calibrated quantities; docs/fe_tire.md).

    Attributes
    ----------
    crown_modulus : float
        Young's modulus [Pa] of the isotropic carcass layer under the tread (carcass + belt
        cords smeared).
    side_modulus : float
        Same for the carcass layer of the sidewalls (carcass cords only).
    carcass_poisson : float
        Poisson's ratio of the carcass layer.
    foundation_modulus : float
        Slab only: Young's modulus ``E_ref`` [Pa] of the equivalent sidewall annulus at
        ``p_ref`` = 500 kPa.
    foundation_exponent : float
        Slab only: ``m`` in ``E_f = E_ref (p / p_ref)^m`` (the sidewall membrane's radial
        stiffness grows with its pressure-made tension).
    foundation_poisson : float
        Slab only: Poisson's ratio of the annulus.
    side_outer : str
        3-D only: material of the outer layer of the sidewalls, ``"rubber"`` (the sidewall
        rubber of Table 5.3) or ``"carcass"`` (the side carcass layer: a bias sidewall that is
        plies through its thickness).
    cords : str
        3-D only: ``"rebar"`` (default): the carcass layers are the cord-rubber material
        :func:`solver.fe.material.neo_hookean_cords` -- the belt/carcass rubber of Table 5.3
        with the cords of Table 5.4 smeared over the layer along their own directions (one
        material row per element: the cord directions follow the element); ``"smeared"``:
        the isotropic neo-Hookean layer of ``crown_modulus`` / ``side_modulus``.
    carcass_angle, belt_angle : float
        Cord angles [deg] to the circumferential direction (Table 5.4: +-50 and +-40; the seed
        measures them from the shells' local 1-direction, which it does not name).
    cord_compression : float
        Fraction of the cord modulus kept in compression (0: the cords go slack).
    cord_scale : float
        Factor ``kappa_ref`` on the cords' ``E A_R / S`` of Table 5.4 at ``p_ref`` = 500 kPa
        (1: the seed's cords; the calibrated default: docs/fe_tire.md).
    cord_exponent : float
        ``m`` in the cord factor ``kappa = kappa_ref (p / p_ref)^m`` (:meth:`cord_factor`; 0: a
        factor independent of the pressure).
    tread_land_ratio : float
        3-D: the tread layer homogenises the lug pattern: with the land ratio ``phi`` < 1 (the
        share of the tread surface that is lugs) it is a compressible neo-Hookean layer of
        ``E = phi E_tread`` (``E_tread = 9 K mu / (3 K + mu)`` of Table 5.3), Poisson's ratio
        0.2 and density ``phi rho_tread`` (lugs free to bulge into the voids); 1: the solid
        tread rubber of Table 5.3.
    """

    crown_modulus: float = 300e6
    side_modulus: float = 80e6
    carcass_poisson: float = 0.3
    foundation_modulus: float = FOUNDATION_E_REF
    foundation_exponent: float = FOUNDATION_EXPONENT
    foundation_poisson: float = 0.3
    side_outer: str = "rubber"
    cords: str = "rebar"
    carcass_angle: float = 50.0
    belt_angle: float = 40.0
    cord_compression: float = 1.0
    cord_scale: float = CORD_SCALE_REF
    cord_exponent: float = CORD_EXPONENT
    tread_land_ratio: float = TREAD_LAND_RATIO

    def validate(self):
        for f in ("crown_modulus", "side_modulus", "foundation_modulus"):
            _pos(f, getattr(self, f))
        if self.cords not in ("rebar", "orthotropic", "smeared"):
            raise KimaValueError("cords", f"must be 'rebar', 'orthotropic' or 'smeared', got {self.cords!r}")
        for f in ("carcass_angle", "belt_angle"):
            v = check_finite(f, getattr(self, f))
            if not 0.0 <= v <= 90.0:
                raise KimaValueError(f, f"must be in [0, 90] deg, got {v}")
        _pos("cord_scale", self.cord_scale)
        _pos("cord_exponent", self.cord_exponent, zero_ok=True)
        v = check_finite("tread_land_ratio", self.tread_land_ratio)
        if not 0.05 <= v <= 1.0:
            raise KimaValueError("tread_land_ratio", f"must be in [0.05, 1], got {v}")
        v = check_finite("cord_compression", self.cord_compression)
        if not 0.0 <= v <= 1.0:
            raise KimaValueError("cord_compression", f"must be in [0, 1], got {v}")
        _pos("foundation_exponent", self.foundation_exponent, zero_ok=True)
        if self.side_outer not in ("rubber", "carcass"):
            raise KimaValueError("side_outer", f"must be 'rubber' or 'carcass', got {self.side_outer!r}")
        for f in ("carcass_poisson", "foundation_poisson"):
            v = check_finite(f, getattr(self, f))
            if not -0.5 < v < 0.5:
                raise KimaValueError(f, f"must be in (-0.5, 0.5), got {v}")
        return self

    def cord_factor(self, inflation):
        """Factor on Table 5.4's cord stiffness at a pressure [Pa]: ``kappa_ref (p / p_ref)^m``.

        ``inflation = 0`` (a mesh built without a pressure) takes the reference pressure 500 kPa.

        >>> round(TireSpec().cord_factor(700e3), 1), TireSpec().cord_factor(0.0) == TireSpec().cord_scale
        (37.5, True)
        """
        p = _pos("inflation", inflation, zero_ok=True)
        return self.cord_scale * ((p if p > 0.0 else CORD_P_REF) / CORD_P_REF) ** self.cord_exponent

    def foundation(self, inflation):
        """Young's modulus [Pa] of the slab's equivalent sidewall annulus at a pressure [Pa].

        >>> round(TireSpec().foundation(700e3) / 1e6, 2)
        5.59
        """
        p = _pos("inflation", inflation, zero_ok=True)
        return self.foundation_modulus * (p / FOUNDATION_P_REF) ** self.foundation_exponent


#: Poisson's ratio of the homogenised lug layer (TireSpec.tread_land_ratio < 1): lugs bulge into the voids.
TREAD_LUG_POISSON = 0.2
#: elem_mat indices of the tire's materials.
MAT_TREAD, MAT_SIDEWALL, MAT_CROWN, MAT_SIDE_CARCASS, MAT_FOUNDATION = 0, 1, 2, 3, 4


def tire_materials(spec=None, inflation=0.0, lugs=False):
    """Materials of the reduced tire, indexed by ``MAT_*`` (seed Table 5.3 rubber).

    Tread and sidewall rubber are the seed's neo-Hookean constants (Table 5.3); the carcass
    layers are neo-Hookean with the calibrated moduli of ``spec`` and the density of the
    belt/carcass rubber (Table 5.3; the cords' own mass is not added); the slab's
    equivalent sidewall annulus (slab) has the modulus ``spec.foundation(inflation)`` and a
    density of 100 kg/m^3 (the sidewalls' mass, about 17 kg, spread over the annulus). With
    ``lugs`` (the 3-D tire) and ``spec.tread_land_ratio < 1`` the tread is the homogenised lug
    layer of :class:`TireSpec`; the slab keeps the solid tread rubber it was calibrated with.
    """
    spec = (spec or TireSpec()).validate()
    rows = _material_rows()

    def rubber(name):
        r = rows[name]
        return neo_hookean_c10(float(r["C10_MPa"]) * 1e6, float(r["D1_per_MPa"]) * 1e-6,
                               float(r["density_kg_m3"]), name=name)
    rho_c = float(rows["belt_carcass_rubber"]["density_kg_m3"])
    tread = rubber("tread")
    if lugs and spec.tread_land_ratio < 1.0:     # the lug layer, homogenised (TireSpec.tread_land_ratio)
        phi = spec.tread_land_ratio
        tread = neo_hookean(phi * float(tread.props[2]), TREAD_LUG_POISSON, phi * tread.rho, name="tread_lugs")
    return [tread, rubber("sidewall"),
            neo_hookean(spec.crown_modulus, spec.carcass_poisson, rho_c, name="crown_carcass"),
            neo_hookean(spec.side_modulus, spec.carcass_poisson, rho_c, name="side_carcass"),
            neo_hookean(max(spec.foundation(inflation), 1e3), spec.foundation_poisson, 100.0,
                        name="sidewall_foundation")]


def fine_ahead_limit(fine_angle=math.radians(32.0), d_theta_coarse=math.radians(15.0)):
    """The largest ``fine_ahead`` [rad] of :func:`tire_mesh`: the fine sector must end a coarse
    element before 180 deg (``pi - d_theta_coarse - fine_angle``; defaults: the mesh's, 133 deg)."""
    return math.pi - d_theta_coarse - fine_angle


def _theta_axis(half_ring, d_fine, d_coarse, fine_angle, fine_ahead=0.0):
    if fine_ahead > 0.0:
        # the full ring with the fine sector from -fine_angle to fine_angle + fine_ahead (the side
        # theta > 0, x > 0, that rolls into contact when the wheel rolls in +x); periodic
        if half_ring:
            raise KimaValueError("fine_ahead", "needs the full ring (half_ring=False)")
        if fine_ahead >= fine_ahead_limit(fine_angle, d_coarse):
            raise KimaValueError("fine_ahead", f"the fine sector ({math.degrees(fine_angle + fine_ahead):.1f} deg "
                                 f"ahead of the bottom) must end a coarse element before 180 deg")
        return graded_axis(-np.pi, np.pi, d_fine, d_coarse, fine=(-fine_angle, fine_angle + fine_ahead),
                           growth=1.3)[:-1], True
    half = graded_axis(0.0, np.pi, d_fine, d_coarse, fine=(0.0, fine_angle), growth=1.3)
    if half_ring:
        return half, False
    return np.concatenate([-half[:0:-1], half[:-1]]), True      # periodic: pi == -pi


def _orient(X, conn):
    vol = hex_volumes(X, conn)
    flip = vol < 0.0
    conn[flip] = conn[flip][:, [4, 5, 6, 7, 0, 1, 2, 3]]
    return conn


def tire_mesh(kind="3d", geometry=None, spec=None, half_ring=True, half_width=True, n_path=8,
              d_theta_fine=math.radians(4.0), d_theta_coarse=math.radians(15.0),
              fine_angle=math.radians(32.0), foundation_layers=3, slab_thickness=None, inflation=0.0,
              carcass_layers=2, fine_ahead=0.0):
    """Build the reduced tire mesh (axle along y through the origin, z up, theta from the bottom).

    Parameters
    ----------
    kind : {"3d", "slab"}
        3-D ring of the cross-section, or the plane-strain ring (one element layer in y).
    geometry : TireGeometry, optional
    spec : TireSpec, optional
        Materials (the carcass moduli, the slab's foundation).
    half_ring : bool
        Model the half ``x >= 0`` (theta in [0, pi]) with symmetry on x = 0 (node set
        ``sym_x``); False: the full ring (periodic in theta).
    half_width : bool
        3-D only: model ``y >= 0`` with symmetry on y = 0 (node set ``sym_y``).
    n_path : int
        3-D: elements along the half section's contour (crown centre to flange).
    d_theta_fine, d_theta_coarse, fine_angle : float
        Circumferential element angle [rad] near the bottom (``theta < fine_angle``) and
        away from it.
    foundation_layers : int
        Slab: element layers of the equivalent sidewall annulus.
    slab_thickness : float, optional
        Slab: y thickness [m] (default the tire width: forces are then per tire).
    inflation : float
        Gauge pressure [Pa] the slab's annulus modulus (:meth:`TireSpec.foundation`) and the 3-D
        tire's cord factor (:meth:`TireSpec.cord_factor`; 0: that of 500 kPa) are taken at.
    carcass_layers : int
        3-D: element layers through the carcass (the cord-rubber layer under the tread and
        sidewall rubber); with ``spec.cords == "rebar"`` the outermost of them carries the belts
        on the crown, the others the carcass plies.
    fine_ahead : float
        Full ring only: the fine sector also covers this angle [rad] beyond ``fine_angle`` on
        the side ``theta > 0`` (x > 0), which rolls into contact when the wheel rolls in +x
        (e.g. the rotation of a run's travel); 0 (default): the symmetric sector.

    Returns
    -------
    TireMesh
    """
    geo = (geometry or TireGeometry()).validate()
    spec = (spec or TireSpec()).validate()
    mats = tire_materials(spec, inflation, lugs=kind == "3d")
    side_out = MAT_SIDEWALL if spec.side_outer == "rubber" else MAT_SIDE_CARCASS
    th, periodic = _theta_axis(half_ring, _pos("d_theta_fine", d_theta_fine),
                               _pos("d_theta_coarse", d_theta_coarse), _pos("fine_angle", fine_angle),
                               _pos("fine_ahead", fine_ahead, zero_ok=True))
    if d_theta_coarse < d_theta_fine:
        raise KimaValueError("d_theta_coarse", "must be >= d_theta_fine")
    nt = th.size
    ni = nt if periodic else nt - 1            # element count around
    if kind == "3d":
        if int(n_path) < 3:
            raise KimaValueError("n_path", f"must be >= 3, got {n_path}")
        nc = int(carcass_layers)
        if nc < 1:
            raise KimaValueError("carcass_layers", f"must be >= 1, got {carcass_layers}")
        y, r, ny, nr = section_contour(geo, int(n_path))
        crown = np.abs(y) <= geo.crown_half_width + 1e-12
        wz = np.clip((geo.crown_half_width + 0.03 - y) / 0.03, 0.0, 1.0)   # blend over 30 mm
        t_out = geo.sidewall_thickness + wz * (geo.tread_thickness - geo.sidewall_thickness)
        t_car = geo.side_carcass + wz * (geo.carcass_thickness - geo.side_carcass)
        if not half_width:                        # mirror to y < 0
            y = np.concatenate([-y[:0:-1], y])
            r = np.concatenate([r[:0:-1], r])
            ny = np.concatenate([-ny[:0:-1], ny])
            nr = np.concatenate([nr[:0:-1], nr])
            t_out = np.concatenate([t_out[:0:-1], t_out])
            t_car = np.concatenate([t_car[:0:-1], t_car])
            crown = np.concatenate([crown[:0:-1], crown])
        nj = y.size
        nk = nc + 2                               # node layers: 0 inner (cavity) ... nc+1 outer
        # through the thickness: k = 0 inner surface, k = 1..nc carcass layers' tops, nc+1 outer surface
        Y = np.empty((nj, nk))
        R = np.empty((nj, nk))
        Y[:, nk - 1], R[:, nk - 1] = y, r
        Y[:, nc], R[:, nc] = y - t_out * ny, r - t_out * nr
        for k in range(nc):
            d = t_car * (nc - k) / nc
            Y[:, k], R[:, k] = Y[:, nc] - d * ny, R[:, nc] - d * nr
        nid = lambda i, j, k: (i % nt) * nj * nk + j * nk + k   # noqa: E731
        X = np.empty((nt * nj * nk, 3))
        for i in range(nt):
            s, c = math.sin(th[i]), math.cos(th[i])
            for j in range(nj):
                for k in range(nk):
                    X[nid(i, j, k)] = (R[j, k] * s, Y[j, k], -R[j, k] * c)
        conn, emat = [], []
        cord_rows = []                             # (element, crown, layer k, theta_c, tangent)
        for i in range(ni):
            tc = 0.5 * (th[i] + th[(i + 1) % nt]) if not (periodic and i == ni - 1) else 0.5 * (th[i] + np.pi)
            for j in range(nj - 1):
                cz = crown[j] and crown[j + 1]
                for k in range(nk - 1):
                    conn.append([nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k),
                                 nid(i, j, k + 1), nid(i + 1, j, k + 1), nid(i + 1, j + 1, k + 1),
                                 nid(i, j + 1, k + 1)])
                    if k < nc:
                        emat.append(MAT_CROWN if cz else MAT_SIDE_CARCASS)
                        if spec.cords != "smeared":
                            dY = 0.5 * (Y[j + 1, k] + Y[j + 1, k + 1] - Y[j, k] - Y[j, k + 1])
                            dR = 0.5 * (R[j + 1, k] + R[j + 1, k + 1] - R[j, k] - R[j, k + 1])
                            cord_rows.append((len(emat) - 1, cz, k, tc, dY, dR,
                                              0.5 * (t_car[j] + t_car[j + 1])))
                    else:
                        emat.append(MAT_TREAD if cz else side_out)
        conn = _orient(X, np.array(conn, dtype=np.int64))
        emat = np.array(emat, dtype=np.int64)
        if cord_rows:
            emat = _cord_materials(mats, emat, cord_rows, spec, nc, spec.cord_factor(inflation))
        ends = [nj - 1] if half_width else [0, nj - 1]
        rim = [nid(i, j, k) for i in range(nt) for j in ends for k in range(nk)]
        tread = [nid(i, j, nk - 1) for i in range(nt) for j in range(nj) if crown[j]]
        outer = [nid(i, j, nk - 1) for i in range(nt) for j in range(nj) if j not in ends]
        inner = [nid(i, j, 0) for i in range(nt) for j in range(nj)]
        faces = [[nid(i, j, 0), nid(i + 1, j, 0), nid(i + 1, j + 1, 0), nid(i, j + 1, 0)]
                 for i in range(ni) for j in range(nj - 1)]
        sym_y = [nid(i, 0, k) for i in range(nt) for k in range(nk)] if half_width else []
        sym_x = ([nid(i, j, k) for i in (0, nt - 1) for j in range(nj) for k in range(nk)]
                 if not periodic else [])
        factor = (2.0 if half_ring else 1.0) * (2.0 if half_width else 1.0)
        plane_strain = False
    elif kind == "slab":
        nf = int(foundation_layers)
        if nf < 1:
            raise KimaValueError("foundation_layers", f"must be >= 1, got {foundation_layers}")
        thick = geo.width if slab_thickness is None else _pos("slab_thickness", slab_thickness)
        r_in = geo.outer_radius - geo.tread_thickness - geo.carcass_thickness
        radii = np.concatenate([np.linspace(geo.rim_radius, r_in, nf + 1),
                                [r_in + geo.carcass_thickness, geo.outer_radius]])
        nk = radii.size
        nid = lambda i, k, l: (i % nt) * nk * 2 + k * 2 + l   # noqa: E731
        X = np.empty((nt * nk * 2, 3))
        for i in range(nt):
            s, c = math.sin(th[i]), math.cos(th[i])
            for k in range(nk):
                for l, yy in enumerate((0.0, thick)):
                    X[nid(i, k, l)] = (radii[k] * s, yy, -radii[k] * c)
        conn, emat = [], []
        for i in range(ni):
            for k in range(nk - 1):
                conn.append([nid(i, k, 0), nid(i + 1, k, 0), nid(i + 1, k + 1, 0), nid(i, k + 1, 0),
                             nid(i, k, 1), nid(i + 1, k, 1), nid(i + 1, k + 1, 1), nid(i, k + 1, 1)])
                emat.append(MAT_FOUNDATION if k < nf else (MAT_CROWN if k == nf else MAT_TREAD))
        conn = _orient(X, np.array(conn, dtype=np.int64))
        rim = [nid(i, 0, l) for i in range(nt) for l in range(2)]
        tread = [nid(i, nk - 1, l) for i in range(nt) for l in range(2)]
        outer = tread
        inner = [nid(i, nf, l) for i in range(nt) for l in range(2)]
        faces = [[nid(i, nf, 0), nid(i + 1, nf, 0), nid(i + 1, nf, 1), nid(i, nf, 1)] for i in range(ni)]
        sym_y = []
        sym_x = [nid(i, k, l) for i in (0, nt - 1) for k in range(nk) for l in range(2)] if not periodic else []
        factor = (2.0 if half_ring else 1.0) * geo.width / thick
        plane_strain = True
    else:
        raise KimaValueError("kind", f"must be '3d' or 'slab', got {kind!r}")
    mesh = Mesh(X, conn, np.array(emat, dtype=np.int64), plane_strain=plane_strain)
    for name, nodes in (("rim", rim), ("tread", tread), ("outer", outer), ("inner", inner), ("sym_x", sym_x),
                        ("sym_y", sym_y)):
        if nodes:
            mesh.add_node_set(name, nodes)
    faces = _orient_faces(mesh, np.array(faces, dtype=np.int64))
    return TireMesh(mesh=mesh, inner_faces=faces, kind=kind, factor=factor, geometry=geo, materials=mats,
                    half_ring=bool(half_ring), half_width=bool(half_width) and kind == "3d")


def _cord_materials(mats, emat, rows, spec, nc, kappa):
    """Append one :func:`neo_hookean_cords` row per carcass element (its cords' directions) to
    ``mats`` and point ``emat`` at them.

    The plies of seed Table 5.4 are smeared over the layers that carry them: on the crown the
    outermost carcass layer carries the two belt plies and the others the four carcass plies
    (all of them when ``nc == 1``: the belt then adds to the same layer as a second pair of
    families is not available, so the belts are left out and said so in docs/fe_tire.md); on
    the sidewalls every carcass layer carries the carcass plies. A ply set of ``n`` plies at
    ``+-alpha`` over the thickness ``t_g`` gives each family ``E_f = (n / 2) E A_R / (S t_g)``
    along ``cos(alpha) e_theta +- sin(alpha) e_m`` (``e_theta`` circumferential, ``e_m`` the
    meridian's tangent); the layer density is the rubber's with the cords' volume fraction
    replaced by the cords' density (Tables 5.3, 5.4).
    """
    rows_db = _material_rows()
    rub = rows_db["belt_carcass_rubber"]
    C10, D1, rho_r = float(rub["C10_MPa"]) * 1e6, float(rub["D1_per_MPa"]) * 1e-6, float(rub["density_kg_m3"])
    plies = ply_sets()
    out = emat.copy()
    for e, cz, k, tc, dY, dR, tcar in rows:
        belt = cz and k == nc - 1 and nc > 1
        key = "belt" if belt else "carcass"
        n, kply, rho_c, phi = plies[key]
        t_g = tcar / nc * (1 if belt else (nc - 1 if (cz and nc > 1) else nc))
        ef = 0.5 * n * kply * kappa / t_g
        if spec.cords == "orthotropic":          # netting projections (cos^4, sin^4) on e_theta, e_m
            a = math.radians(spec.belt_angle if belt else spec.carcass_angle)
            ef_t, ef_m = 2.0 * ef * math.cos(a) ** 4, 2.0 * ef * math.sin(a) ** 4
        frac = min(n * phi / t_g, 0.9)
        rho = rho_r * (1.0 - frac) + rho_c * frac
        a = math.radians(spec.belt_angle if belt else spec.carcass_angle)
        et = np.array([math.cos(tc), 0.0, math.sin(tc)])
        em = np.array([dR * math.sin(tc), dY, -dR * math.cos(tc)])
        em /= np.linalg.norm(em)
        if spec.cords == "orthotropic":
            fam = [(ef_t, et), (ef_m, em)]
        else:
            fam = [(ef, math.cos(a) * et + math.sin(a) * em), (ef, math.cos(a) * et - math.sin(a) * em)]
        out[e] = len(mats)
        mats.append(neo_hookean_cords(C10, D1, rho, fam, compression=spec.cord_compression, name=f"{key}_cords"))
    return out


def _orient_faces(mesh, faces):
    """Order each face so that its area vector points out of its wall element (into the cavity)."""
    X = mesh.X
    A = 0.5 * np.cross(X[faces[:, 2]] - X[faces[:, 0]], X[faces[:, 3]] - X[faces[:, 1]])
    fc = X[faces].mean(axis=1)
    # the element owning the face: the one containing all four nodes
    owner = np.empty(len(faces), dtype=np.int64)
    node_el = {}
    for e, row in enumerate(mesh.conn):
        for n in row:
            node_el.setdefault(int(n), set()).add(e)
    for f, fa in enumerate(faces):
        common = {e for e in set.intersection(*(node_el[int(n)] for n in fa))
                  if mesh.elem_mat[e] != MAT_FOUNDATION}    # the slab's annulus is not the wall
        if len(common) != 1:
            raise KimaValueError("inner_faces", f"face {f} is not on the boundary of one element")
        owner[f] = common.pop()
    ec = X[mesh.conn[owner]].mean(axis=1)
    flip = np.einsum("ij,ij->i", A, fc - ec) < 0.0
    faces[flip] = faces[flip][:, ::-1]
    return faces


def lumped_mass(mesh, materials):
    """Lumped nodal masses [kg] (element mass rho V / 8 to each of its nodes)."""
    rho = np.array([m.props[1] for m in materials])[mesh.elem_mat]
    m = np.zeros(mesh.n_nodes)
    np.add.at(m, mesh.conn, (rho * mesh.volumes() / 8.0)[:, None])
    return m


#: Default ``k dt^2 / m`` of the rim tie springs.
TIE_RATIO = 0.5


def stable_step(tm, safety=0.9):
    """Estimate of the engine's stable time step [s] of a tire mesh (undeformed, no damping).

    Per element ``l = (sum_k 1 / a_k^2)^(-1/2)`` with ``a_k`` the mean edge lengths in the
    three local directions (a cube of edge h: ``h / sqrt(3)``, the engine's bound,
    docs/fe.md) and ``dt = safety * min l / c``, ``c = sqrt(M / rho)``.
    """
    return float(safety * np.min(element_steps(tm.mesh, tm.materials)))


def element_steps(mesh, materials):
    """Per element the estimate ``l / c`` of :func:`stable_step` [s] (no safety factor) of a mesh
    whose ``elem_mat`` indexes ``materials``."""
    X = mesh.X[mesh.conn]
    a1 = np.linalg.norm(X[:, [1, 2, 5, 6]] - X[:, [0, 3, 4, 7]], axis=2).mean(axis=1)
    a2 = np.linalg.norm(X[:, [3, 2, 7, 6]] - X[:, [0, 1, 4, 5]], axis=2).mean(axis=1)
    a3 = np.linalg.norm(X[:, 4:] - X[:, :4], axis=2).mean(axis=1)
    l = 1.0 / np.sqrt(1.0 / a1 ** 2 + 1.0 / a2 ** 2 + 1.0 / a3 ** 2)
    rho = np.array([m.props[1] for m in materials])[mesh.elem_mat]
    M = np.array([wave_modulus(np.ascontiguousarray(m.props)) for m in materials])[mesh.elem_mat]
    return l / np.sqrt(M / rho)


# ---- providers ------------------------------------------------------------------------------

@njit
def _face_pressure(x, faces, k, p, f, fprev, xprev, first):
    """Scalar kernel: follower-pressure forces of face ``k`` added to ``f``; returns the work
    increment since the last call (trapezoidal), and the face's volume term ``c . A`` [m^3].

    ``fprev (nf, 3)`` and ``xprev (nf, 4, 3)`` hold the face's nodal force and positions of the
    last call (one force vector per face: all four nodes get ``-p A / 4``)."""
    a0, a1, a2, a3 = faces[k, 0], faces[k, 1], faces[k, 2], faces[k, 3]
    d1x, d1y, d1z = x[a2, 0] - x[a0, 0], x[a2, 1] - x[a0, 1], x[a2, 2] - x[a0, 2]
    d2x, d2y, d2z = x[a3, 0] - x[a1, 0], x[a3, 1] - x[a1, 1], x[a3, 2] - x[a1, 2]
    Ax = 0.5 * (d1y * d2z - d1z * d2y)
    Ay = 0.5 * (d1z * d2x - d1x * d2z)
    Az = 0.5 * (d1x * d2y - d1y * d2x)
    fx, fy, fz = -0.25 * p * Ax, -0.25 * p * Ay, -0.25 * p * Az
    dw = 0.0
    cx = cy = cz = 0.0
    for j in range(4):
        n = faces[k, j]
        f[n, 0] += fx
        f[n, 1] += fy
        f[n, 2] += fz
        if not first:
            dw += 0.5 * ((fprev[k, 0] + fx) * (x[n, 0] - xprev[k, j, 0]) + (fprev[k, 1] + fy) * (x[n, 1] - xprev[k, j, 1])
                         + (fprev[k, 2] + fz) * (x[n, 2] - xprev[k, j, 2]))
        xprev[k, j, 0], xprev[k, j, 1], xprev[k, j, 2] = x[n, 0], x[n, 1], x[n, 2]
        cx += 0.25 * x[n, 0]
        cy += 0.25 * x[n, 1]
        cz += 0.25 * x[n, 2]
    fprev[k, 0], fprev[k, 1], fprev[k, 2] = fx, fy, fz
    return dw, cx * Ax + cy * Ay + cz * Az


@njit
def pressure_forces(x, faces, p, f, fprev, xprev, first, out):
    """Array kernel: the follower pressure ``p`` [Pa] on all faces; ``out`` = (work increment [J],
    -1/3 sum c.A [m^3], resultant x, y, z [N])."""
    w = 0.0
    v = 0.0
    rx = ry = rz = 0.0
    for k in range(faces.shape[0]):
        dw, cv = _face_pressure(x, faces, k, p, f, fprev, xprev, first)
        w += dw
        v += cv
        rx += 4.0 * fprev[k, 0]
        ry += 4.0 * fprev[k, 1]
        rz += 4.0 * fprev[k, 2]
    out[0], out[1], out[2], out[3], out[4] = w, -v / 3.0, rx, ry, rz


class InflationPressure:
    """Follower inflation pressure on the inner faces: a force provider of the engine.

    Every call the current vector area of each face, ``A = 0.5 (x2 - x0) x (x3 - x1)``
    (exact for a bilinear quadrilateral, pointing into the cavity), gives each of its four
    nodes ``-p A / 4`` (the pressure pushes the wall away from the cavity). The work of these
    forces is counted with the trapezoidal rule on the node displacements (as the engine's
    external work) in ``pressure_work``; the cavity volume change ``-1/3 sum c_f . A`` of the
    faces (closed by a fixed rim) is recorded, so that ``W = integral p dV`` can be checked.
    Kernels: :func:`_face_pressure` (one face) -> :func:`pressure_forces` (all faces).

    Parameters
    ----------
    faces : ndarray (nf, 4) int64
        Faces, ordered as :attr:`TireMesh.inner_faces`.
    pressure : float or callable
        Gauge pressure [Pa], constant or ``p(t)``.
    name : str
        Prefix of the history columns.
    factor : float
        Multiplier to whole-tire values in the history (symmetry).
    """

    def __init__(self, faces, pressure, name="inflation", factor=1.0):
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 4 or self.faces.size == 0:
            raise KimaValueError("faces", "must be a non-empty (nf, 4) array")
        self._p = pressure if callable(pressure) else (lambda t, _p=check_finite("pressure", pressure): _p)
        self.name = str(name)
        self.factor = _pos("factor", factor)
        nf = self.faces.shape[0]
        self._fprev = np.zeros((nf, 3))
        self._xprev = np.zeros((nf, 4, 3))
        self._out = np.zeros(5)
        self._first = True
        self.work = 0.0
        self.resultant = np.zeros(3)
        self.volume0 = None
        self.volume = 0.0
        self.p = 0.0

    def apply(self, t, dt, x, v, f):
        p = check_finite("pressure", self._p(t))
        pressure_forces(x, self.faces, p, f, self._fprev, self._xprev, self._first, self._out)
        self._first = False
        self.work += float(self._out[0])
        self.volume = float(self._out[1])
        if self.volume0 is None:
            self.volume0 = self.volume
        self.resultant[:] = self._out[2:5]
        self.p = p

    def energy(self):
        """``pressure_work`` [J] (the modelled part; already inside the engine's external work)."""
        return {"pressure_work": self.work}

    def history(self):
        """Current values (the engine writes them at each history row): pressure [Pa], cavity
        volume change of the whole tire [m^3], resultant of the modelled part [N]."""
        n = self.name
        dv = 0.0 if self.volume0 is None else (self.volume - self.volume0) * self.factor
        return {f"{n}_p_Pa": self.p, f"{n}_dV_m3": dv, f"{n}_R_x_N": float(self.resultant[0]),
                f"{n}_R_z_N": float(self.resultant[2])}


class RimTie:
    """Tie of the bead nodes to a rigid rim body by stiff penalty springs: a force provider.

    Each tied node ``i`` has an anchor ``a_i`` fixed in the body frame (its reference
    position); the spring ``k_i (c + R a_i - x_i)`` pulls it to the anchor, and the body
    feels the opposite force and moment. The body (:class:`solver.fe.contact.RigidBody`)
    moves by its :class:`~solver.fe.contact.Motion` exactly as a contact body does: imposed
    velocity or displacement, or force control of any of its six degrees of freedom (mass,
    inertia and an applied load, e.g. the wheel load), integrated with the engine's central
    differences inside :meth:`apply`.

    Parameters
    ----------
    body : RigidBody
        The rim (its shape is not used; any shape of the contact module will do).
    nodes : array_like of int
        Tied nodes.
    X : ndarray (nn, 3)
        Reference coordinates [m].
    k : float or array_like (ns,)
        Spring stiffness per node [N/m] (:meth:`from_mesh`: ``factor M A / h``).
    mass : array_like (ns,), optional
        Lumped masses of the tied nodes [kg] (stability check).
    """

    def __init__(self, body, nodes, X, k, mass=None):
        if not isinstance(body, RigidBody):
            raise KimaValueError("body", f"must be a RigidBody, got {type(body).__name__}")
        self.body = body
        self.nodes = np.asarray(nodes, dtype=np.int64).ravel()
        if self.nodes.size == 0:
            raise KimaValueError("nodes", "no tied nodes")
        self.k = np.broadcast_to(np.asarray(k, float), (self.nodes.size,)).copy()
        if not np.all(np.isfinite(self.k)) or np.any(self.k <= 0.0):
            raise KimaValueError("k", "tie stiffness must be finite and > 0")
        self.anchor = (np.asarray(X, float)[self.nodes] - body.c) @ body.R   # body frame
        self.mass = None if mass is None else np.asarray(mass, float).reshape(-1)
        self.work = 0.0
        self.elastic = 0.0
        self._buf = None                     # scratch of the fused path

    @classmethod
    def from_mesh(cls, body, tm, stiffness_ratio=TIE_RATIO, dt=None):
        """Tie the node set ``rim`` of a :class:`TireMesh` as stiffly as the time step allows.

        ``k_i = stiffness_ratio m_i / dt_est^2`` with the lumped node mass ``m_i`` and the
        estimated stable step :func:`stable_step`: the spring's ``k dt^2 / m`` stays at
        ``stiffness_ratio`` (default 0.5) below the central-difference limit
        ``4 (1 - (dt/dt_crit)^2)`` (0.76 at the engine's safety factor 0.9). This is far
        stiffer than the elements next to the rim, so the tie adds no visible compliance.
        ``dt`` [s]: the step the run will take when it is longer than the estimate (mass
        scaling: the springs are then softened to keep ``k dt^2 / m <= stiffness_ratio``).
        """
        mesh = tm.mesh
        nodes = mesh.node_sets["rim"]
        r = _pos("stiffness_ratio", stiffness_ratio)
        if r > 0.75:
            raise KimaValueError("stiffness_ratio", f"must be <= 0.75 (stability), got {r}")
        m = lumped_mass(mesh, tm.materials)[nodes]
        dt = max(stable_step(tm), 0.0 if dt is None else _pos("dt", dt))
        return cls(body, nodes, mesh.X, r * m / dt ** 2, mass=m)

    def check_stability(self, dt, dt_crit):
        """``k dt^2 / m <= 4 (1 - (dt/dt_crit)^2)`` for every tied node (as the contact's)."""
        if self.mass is None:
            raise KimaValueError("mass", "the stability check needs the tied node masses")
        s = dt / dt_crit
        ratio = float(np.max(self.k * dt * dt / self.mass))
        if ratio > 4.0 * (1.0 - s * s):
            raise KimaValueError("rim_tie_factor", f"tie springs too stiff for dt = {dt:.3e} s: "
                                 f"k dt^2/m = {ratio:.3g} > {4.0 * (1.0 - s * s):.3g}")
        return ratio

    #: Run the springs through the fused kernel :func:`solver.fe.substep.tie_forces` (one compiled
    #: call; bit-identical to the NumPy path, which ``False`` runs).
    FUSED = True

    def apply(self, t, dt, x, v, f):
        b = self.body
        h = b.move_to(float(t))
        vel = b.pose[12:].copy()
        target = b.c + self.anchor @ b.R.T
        if self.FUSED:
            if self._buf is None:
                self._buf = (np.zeros((self.nodes.size, 3)), np.zeros(self.nodes.size), np.empty(6))
            fn, buf, F = self._buf
            elastic = tie_forces(x, self.nodes, target, b.c, self.k, f, fn, buf, F)
        else:
            d = target - x[self.nodes]
            fn = self.k[:, None] * d
            np.add.at(f, self.nodes, fn)
            arm = target - b.c
            F = np.empty(6)
            F[:3] = -fn.sum(axis=0)
            F[3:] = -np.cross(arm, fn).sum(axis=0)
            elastic = 0.5 * float(np.sum(self.k * np.sum(d * d, axis=1)))
        self.work -= 0.5 * float((b.force + F) @ vel) * h
        b.force[:] = F
        self.elastic = float(elastic)
        b.set_velocity(float(t), h, float(dt), b.force)

    def energy(self):
        """``rim_work`` (by the rim on the tire) and ``rim_tie_elastic`` (stored in the ties now) [J]."""
        return {"rim_work": self.work, "rim_tie_elastic": self.elastic}

    def history(self):
        """Current values: the tire's force and moment on the rim [N, N m], its pose [m, rad]."""
        n, b = self.body.name, self.body
        F = b.force
        return {f"{n}_F_x_N": float(F[0]), f"{n}_F_y_N": float(F[1]), f"{n}_F_z_N": float(F[2]),
                f"{n}_M_y_Nm": float(F[4]), f"{n}_x_m": float(b.c[0]), f"{n}_z_m": float(b.c[2]),
                f"{n}_rot_y_rad": float(b.rotation_angle[1])}


# ---- the rigid-plate load test (seed ch. 5.5.3) ----------------------------------------------

def _smooth(s):
    """Half-cosine ramp 0 -> 1 on s in [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 * (1.0 - math.cos(math.pi * s))


@dataclass
class PlateTestResult:
    """Load-deflection of the tire pressed onto a rigid plate (:func:`plate_test`).

    Attributes
    ----------
    time_s, deflection_m, load_N : ndarray
        History of the loading leg: tire deflection (bottom of the tread relative to the rim,
        from the inflated shape) and the plate's load on the whole tire.
    rim_load_N : ndarray
        The rim's reaction (whole tire) at the same rows: equal to ``load_N`` in equilibrium.
    contact_area_m2 : ndarray
        Whole-tire contact area (faces of tread nodes in contact) at the same rows.
    inflation : float
        Gauge pressure [Pa].
    inflation_growth_m : float
        Radial growth of the tread bottom under the pressure alone.
    energies : dict
        The engine's energies (incl. the providers') at the end [J].
    fe : FEResult
    tire : TireMesh
    wall_s, cpu_s : float
    """

    time_s: np.ndarray
    deflection_m: np.ndarray
    load_N: np.ndarray
    rim_load_N: np.ndarray
    contact_area_m2: np.ndarray
    inflation: float
    inflation_growth_m: float
    energies: dict
    fe: object
    tire: TireMesh
    wall_s: float
    cpu_s: float

    def deflection_at(self, load):
        """Deflection [m] at a whole-tire load [N] on the loading leg (linear interpolation).

        Raises KimaValueError (field ``load``) when the run did not reach that load."""
        F = np.maximum.accumulate(self.load_N)
        if not (0.0 < load <= F[-1]):
            raise KimaValueError("load", f"{load:.4g} N outside the loads reached (max {F[-1]:.4g} N)")
        return float(np.interp(load, F, self.deflection_m))

    def compare_seed(self, loads):
        """Rows ``(load_N, deflection_m, seed_deflection_m, relative error)`` at the given loads."""
        return [(F, d, s, d / s - 1.0) for F in loads
                for d, s in [(self.deflection_at(F), seed_deflection(F, self.inflation))]]


class _ContactArea:
    """Provider recording the contact area [m^2]: each tread face counts with the share of its
    nodes in contact (a quarter per node, the nodes' tributary areas)."""

    def __init__(self, contact, faces, X):
        self.contact, self.faces = contact, faces
        xf = X[faces]
        self.area = 0.5 * np.linalg.norm(np.cross(xf[:, 2] - xf[:, 0], xf[:, 3] - xf[:, 1]), axis=1)
        self.pos = {int(n): i for i, n in enumerate(contact.nodes)}
        self.fidx = np.array([[self.pos[int(n)] for n in f] for f in faces], dtype=np.int64)
        self.a = 0.0
        self._due = True

    def apply(self, t, dt, x, v, f):
        self._due = True                 # evaluated lazily, only when the engine writes a row

    def energy(self):
        return {}

    def history(self):
        if self._due:
            on = np.any(self.contact._fnode != 0.0, axis=1)
            self.a = float(np.sum(self.area * on[self.fidx].mean(axis=1)))   # tributary share
            self._due = False
        return {"contact_area_m2": self.a}


def plate_test(inflation=500e3, kind="3d", spec=None, geometry=None, travel=0.045, mesh_options=None,
               t_inflate=0.04, t_settle=0.03, t_load=0.25, rayleigh_alpha=60.0, mu=0.6, penalty_factor=1.0,
               mass_scaling_dt=None, gap=0.05, out=None, name="tire_plate", progress=False, load=None,
               rim_mass=40.0, t_hold=0.15):
    """Inflate the tire, then press a rigid plate onto it (seed ch. 5.5.3, "tire loading").

    Displacement control (default): the plate moves up, the rim is held. Force control
    (``load`` given): the plate is held and the rim, free in z with ``rim_mass``, is loaded
    with ``load`` ramped in over ``t_load`` (half cosine) and held ``t_hold`` -- the way a
    rolling run drives its wheel.

    The rim is held (tied to a still rigid body), the pressure ramps in over ``t_inflate``
    (half cosine) and is held ``t_settle``; then the plate (1 m x 0.8 m, seed ch. 5.5.3),
    starting ``gap`` below the unloaded tread, moves up by ``gap + travel`` in ``t_load``
    (half-cosine ramp). Mass-proportional damping ``rayleigh_alpha`` keeps the loading
    quasi-static.

    Parameters
    ----------
    inflation : float
        Gauge pressure [Pa].
    kind : {"3d", "slab"}
    spec, geometry : TireSpec, TireGeometry, optional
    travel : float
        Plate travel beyond the unloaded tread [m] (about the largest deflection).
    mesh_options : dict, optional
        Keyword arguments of :func:`tire_mesh`.
    t_inflate, t_settle, t_load : float
        Phase durations [s].
    rayleigh_alpha : float
        Mass-proportional damping [1/s].
    mu : float
        Tread-plate Coulomb friction.
    penalty_factor : float
        Contact penalty factor (:mod:`solver.fe.contact`).
    mass_scaling_dt : float, optional
        Engine mass scaling target [s] (quasi-static test: allowed).
    gap : float
        Initial gap between plate and tread [m].
    load : float, optional
        Whole-tire wheel load [N] for force control.
    rim_mass : float
        Rim mass [kg] (whole rim) under force control.
    t_hold : float
        Force control: time the full load is held [s].
    out : str or Path, optional
        Output folder (engine history/fields/PNG and the load-deflection PNG).
    name : str
    progress : bool

    Returns
    -------
    PlateTestResult
    """
    import time as _time
    p = _pos("inflation", inflation)
    for f, v in (("travel", travel), ("t_inflate", t_inflate), ("t_load", t_load), ("gap", gap)):
        _pos(f, v)
    _pos("t_settle", t_settle, zero_ok=True)
    _pos("rayleigh_alpha", rayleigh_alpha, zero_ok=True)
    tm = tire_mesh(kind, geometry=geometry, spec=spec, inflation=p, **(mesh_options or {}))
    mesh, geo = tm.mesh, tm.geometry
    model = FEModel(mesh, tm.materials)
    if "sym_x" in mesh.node_sets:
        model.roller("sym_x", "x")
    if "sym_y" in mesh.node_sets:
        model.roller("sym_y", "y")
    t0 = t_inflate + t_settle
    press = InflationPressure(tm.inner_faces, lambda t: p * _smooth(t / t_inflate), factor=tm.factor)
    z0 = -(geo.outer_radius + gap)
    lift = gap + travel
    if load is None:
        rim_motion = Motion()
        plate_motion = Motion(displacement=lambda t: (0.0, 0.0, lift * _smooth((t - t0) / t_load), 0.0, 0.0, 0.0))
        t_end = t0 + t_load
    else:
        Fz = _pos("load", load) / tm.factor
        rim_motion = Motion(free=("z",), mass=_pos("rim_mass", rim_mass) / tm.factor,
                            load=lambda t: (0.0, 0.0, -Fz * _smooth((t - t0) / t_load), 0.0, 0.0, 0.0))
        plate_motion = Motion()
        t_end = t0 + t_load + _pos("t_hold", t_hold, zero_ok=True)
    rim = RigidBody("rim", Plate(0.1, 0.1), position=(0.0, 0.0, 0.0), motion=rim_motion)
    tie = RimTie.from_mesh(rim, tm, dt=mass_scaling_dt)
    plate = RigidBody("plate", Plate(1.0, 0.8, thickness=0.1), position=(0.0, 0.5 * (geo.width if kind == "slab" else 0.0), z0),
                      rotation=(math.pi, 0.0, 0.0), motion=plate_motion)
    tread = mesh.node_sets["tread"]
    contact = RigidContact.from_mesh([plate], mesh.X, mesh.conn, mesh.node_sets["outer"],
                                     wave_modulus=np.array([wave_modulus(np.ascontiguousarray(m.props)) for m in tm.materials])[tm.mesh.elem_mat], mass=lumped_mass(mesh, tm.materials),
                                     penalty_factor=penalty_factor, mu=mu)
    area = _ContactArea(contact, mesh.surface_faces("outer"), mesh.X)
    for prov in (press, tie, contact, area):
        model.add_provider(prov)
    bottom = int(tread[np.argmin(mesh.X[tread, 2])])
    model.probe("bottom", [bottom])
    model.probe("rim_nodes", "rim")
    st = ExplicitSettings(t_end=t_end, rayleigh_alpha=rayleigh_alpha, mass_scaling_dt=mass_scaling_dt,
                          history_interval=t_end / 400.0, output_dir=out, name=name, progress=progress,
                          png=out is not None)
    c0 = _time.process_time()
    r = run(model, st)
    cpu = _time.process_time() - c0
    h = r.history
    t = h["time_s"]
    ub = h["bottom_u_z_m"] - h["rim_nodes_u_z_m"]
    i0 = int(np.searchsorted(t, t0))
    growth = -float(ub[i0])
    load = -h["plate_F_z_N"] * tm.factor
    sel = t >= t0
    res = PlateTestResult(time_s=t[sel], deflection_m=ub[sel] - ub[i0], load_N=load[sel],
                          rim_load_N=h["rim_F_z_N"][sel] * tm.factor,
                          contact_area_m2=h["contact_area_m2"][sel] * tm.factor, inflation=p,
                          inflation_growth_m=growth, energies=r.energies, fe=r, tire=tm, wall_s=r.wall_s, cpu_s=cpu)
    if out is not None:
        plot_plate_test([res], f"{out}/{name}_load_deflection.png")
        plot_tire(res, f"{out}/{name}_tire.png", plate_z=float(h["plate_z_m"][-1]))
    return res


def plot_plate_test(results, path, title=None):
    """PNG: load against deflection of plate tests with the seed's Table 5.10 laws."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, res in enumerate(results):
        col = f"C{k}"
        lab = f"FE {res.tire.kind}, {res.inflation / 1e3:.0f} kPa"
        ax[0].plot(res.deflection_m * 1e3, res.load_N / 1e3, col, label=lab)
        d = np.linspace(0.0, max(res.deflection_m.max(), 1e-3), 100)
        ax[0].plot(d * 1e3, [seed_load(x, res.inflation) / 1e3 for x in d], col + "--",
                   label=f"seed Table 5.10, {res.inflation / 1e3:.0f} kPa")
        ok = res.load_N > 1e3
        ax[1].plot(res.load_N[ok] / 1e3, res.load_N[ok] / np.maximum(res.contact_area_m2[ok], 1e-9) / 1e6, col,
                   label=f"mean contact pressure, {res.inflation / 1e3:.0f} kPa")
        ax[1].axhline(res.inflation / 1e6, color=col, ls=":", label=f"inflation {res.inflation / 1e3:.0f} kPa")
    ax[0].set_xlabel("tire deflection [mm]")
    ax[0].set_ylabel("wheel load [kN]")
    ax[0].set_ylim(0, None)
    ax[0].grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("wheel load [kN]")
    ax[1].set_ylabel("load / contact area [MPa]")
    ax[1].grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    fig.suptitle(title or "Reduced FE tire on a rigid plate")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def inflate(inflation=500e3, kind="3d", spec=None, geometry=None, mesh_options=None, t_inflate=0.03,
            t_settle=0.03, rayleigh_alpha=60.0, out=None, name="tire_inflate", progress=False, mass_scaling_dt=None):
    """Inflate the tire on a held rim (seed ch. 5.5.2): the pressure ramps in (half cosine)
    over ``t_inflate`` and is held ``t_settle`` with mass-proportional damping (``mass_scaling_dt``:
    the engine's mass-scaling target step [s], e.g. :data:`MASS_SCALING_3D`).

    Returns
    -------
    (FEResult, TireMesh, InflationPressure, RimTie)
    """
    p = _pos("inflation", inflation)
    _pos("t_inflate", t_inflate)
    _pos("t_settle", t_settle, zero_ok=True)
    tm = tire_mesh(kind, geometry=geometry, spec=spec, inflation=p, **(mesh_options or {}))
    model = FEModel(tm.mesh, tm.materials)
    if "sym_x" in tm.mesh.node_sets:
        model.roller("sym_x", "x")
    if "sym_y" in tm.mesh.node_sets:
        model.roller("sym_y", "y")
    press = InflationPressure(tm.inner_faces, lambda t: p * _smooth(t / t_inflate), factor=tm.factor)
    tie = RimTie.from_mesh(RigidBody("rim", Plate(0.1, 0.1), position=(0.0, 0.0, 0.0)), tm, dt=mass_scaling_dt)
    model.add_provider(press)
    model.add_provider(tie)
    t_end = t_inflate + t_settle
    r = run(model, ExplicitSettings(t_end=t_end, rayleigh_alpha=rayleigh_alpha, output_dir=out, name=name,
                                    mass_scaling_dt=mass_scaling_dt,
                                    progress=progress, png=out is not None, history_interval=t_end / 100.0))
    return r, tm, press, tie


def slab_ring_growth(inflation, geometry=None, spec=None):
    """Closed-form radial growth [m] of the inflated plane-strain slab (small strains).

    The crown (carcass + tread layers) is a thin ring: each layer ``k`` (mid radius ``R_k``)
    carries the hoop force ``E_k t_k / (1 - nu_k^2) u / R_k`` (plane strain); the equivalent-sidewall
    annulus between the rim (held, ``u(a) = 0``) and the ring's inner radius ``b`` is a thick
    cylinder in plane strain (Lame: ``u = A (r - a^2 / r)``), of radial stiffness
    ``k_f = (2 (lambda + mu) + 2 mu a^2 / b^2) / (b - a^2 / b)`` [Pa/m]. Equilibrium of the
    ring, ``(p - k_f u) b = sum_k (E t)'_k u / R_k``, gives
    ``u = p b / (sum_k (E t)'_k / R_k + k_f b)``, the radial displacement of the ring's inner
    surface (the layers' thinning under the hoop strain is neglected).

    Parameters
    ----------
    inflation : float
        Gauge pressure [Pa].
    geometry : TireGeometry, optional
    spec : TireSpec, optional

    Returns
    -------
    float
        Radial displacement of the ring [m].
    """
    g = (geometry or TireGeometry()).validate()
    mats = tire_materials(spec, inflation)
    a = g.rim_radius
    b = g.outer_radius - g.tread_thickness - g.carcass_thickness

    def lame(m):
        E, nu = float(m.props[2]), float(m.props[3])
        return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu)), E, nu
    lam, mu, _, _ = lame(mats[MAT_FOUNDATION])
    kf = (2 * (lam + mu) + 2 * mu * a * a / (b * b)) / (b - a * a / b)
    ring = 0.0
    for k, t, Rk in ((MAT_CROWN, g.carcass_thickness, b + 0.5 * g.carcass_thickness),
                     (MAT_TREAD, g.tread_thickness, g.outer_radius - 0.5 * g.tread_thickness)):
        _, _, E, nu = lame(mats[k])
        ring += E * t / (1 - nu * nu) / Rk
    return _pos("inflation", inflation) * b / (ring + kf * b)


# ---- command line: kima fe tire ----------------------------------------------------------------

def write_plate_test(res, path):
    """CSV of the loading leg: ``time_s, deflection_m, load_N, rim_load_N, contact_area_m2,
    seed_load_N`` (whole tire; ``seed_load_N`` the Table 5.10 law at the same deflection)."""
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "deflection_m", "load_N", "rim_load_N", "contact_area_m2", "seed_load_N"])
        for row in zip(res.time_s, res.deflection_m, res.load_N, res.rim_load_N, res.contact_area_m2):
            w.writerow([f"{v:.8g}" for v in row] + [f"{seed_load(max(row[1], 0.0), res.inflation):.8g}"])
    return path


def register_tire(sub):
    """Add ``kima fe tire`` (the rigid-plate load test of the reduced tire) to the ``fe`` parser."""
    p = sub.add_parser("tire", help="reduced deformable tire on a rigid plate: load-deflection vs seed Table 5.10",
                       description="Inflate the reduced FE tire (docs/fe_tire.md) and press a rigid plate onto it; "
                                   "writes the load-deflection CSV and PNG and compares with the seed's Table 5.10.")
    p.add_argument("--inflation", type=float, nargs="+", default=[500e3, 700e3], metavar="PA",
                   help="gauge pressure(s) [Pa] (default 500e3 700e3)")
    p.add_argument("--kind", choices=("slab", "3d"), default="slab", help="plane-strain slab (default) or 3-D")
    p.add_argument("--travel", type=float, default=0.045, help="plate travel beyond the tread [m] (default 0.045)")
    p.add_argument("--loads", type=float, nargs="+", default=[20e3, 25e3, 30e3, 35e3], metavar="N",
                   help="loads [N] of the comparison table")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(func=_cli_tire)


def _cli_tire(args):
    import sys
    from pathlib import Path
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for p in args.inflation:
        name = f"tire_{args.kind}_{p / 1e3:.0f}kPa"
        print(f"plate test: {args.kind}, {p / 1e3:.0f} kPa", file=sys.stderr)
        res = plate_test(p, kind=args.kind, travel=args.travel, out=str(out), name=name,
                         progress=not args.no_progress, mass_scaling_dt=MASS_SCALING_3D if args.kind == "3d" else None)
        write_plate_test(res, out / f"{name}_load_deflection.csv")
        results.append(res)
        for F, d, s, err in res.compare_seed([F for F in args.loads if F <= res.load_N.max()]):
            print(f"{p / 1e3:.0f} kPa  {F / 1e3:6.1f} kN  deflection {d * 1e3:6.2f} mm  seed {s * 1e3:6.2f} mm  "
                  f"{100 * err:+6.1f} %")
        print(f"  inflation growth {res.inflation_growth_m * 1e3:.2f} mm, balance error "
              f"{res.energies['balance_error']:.2e}, wall {res.wall_s:.1f} s, cpu {res.cpu_s:.1f} s")
    png = plot_plate_test(results, out / f"tire_{args.kind}_load_deflection.png")
    print(f"{png}")
    return 0


def _plane_faces(mesh, axis, value=0.0, tol=1e-9):
    """Element faces whose four nodes lie on the plane ``X[:, axis] = value``: (faces, owner)."""
    loc = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    on = np.abs(mesh.X[:, axis] - value) < tol
    faces, owner = [], []
    for f in loc:
        fc = mesh.conn[:, f]
        hit = np.all(on[fc], axis=1)
        faces.append(fc[hit])
        owner.append(np.flatnonzero(hit))
    return np.concatenate(faces), np.concatenate(owner)


def plot_tire(res, path, plate_z=None):
    """PNG of the deformed tire (true scale) coloured by the von Mises stress, over the undeformed
    outline: the side view of the plane y = 0 and, for 3-D meshes, the cross-section x = 0
    (bottom and top of the ring)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    tm = res.tire if hasattr(res, "tire") else res[0]
    fe = res.fe if hasattr(res, "fe") else res[1]
    mesh = tm.mesh
    x = mesh.X + fe.u
    s = fe.sig
    mises = np.sqrt(0.5 * ((s[:, 0] - s[:, 1]) ** 2 + (s[:, 1] - s[:, 2]) ** 2 + (s[:, 2] - s[:, 0]) ** 2)
                    + 3.0 * (s[:, 3] ** 2 + s[:, 4] ** 2 + s[:, 5] ** 2)) / 1e6
    views = [("side view, plane y = 0", 1, (0, 2), "x [m]", "z [m]")]
    if tm.kind == "3d":
        views.append(("cross-section x = 0 at the bottom (contact)", 0, (1, 2), "y [m]", "z [m]"))
    fig, axs = plt.subplots(1, len(views), figsize=(6.0 * len(views) + 1.0, 6.0), squeeze=False,
                            gridspec_kw=dict(width_ratios=[1.0] * len(views)))
    vmax = float(mises.max()) if mises.size else 1.0
    for ax, (title, axis, (a, b), xl, yl) in zip(axs[0], views):
        faces, owner = _plane_faces(mesh, axis)
        ax.add_collection(PolyCollection(mesh.X[faces][:, :, [a, b]], facecolor="none", edgecolor="0.7", lw=0.5))
        pc = PolyCollection(x[faces][:, :, [a, b]], array=mises[owner], cmap="viridis", edgecolor="k", lw=0.3)
        pc.set_clim(0.0, vmax)
        ax.add_collection(pc)
        if plate_z is not None:
            ax.axhline(plate_z, color="C3", lw=1.5, label="rigid plate")
            ax.legend(loc="upper right", fontsize=8)
        ax.autoscale()
        if axis == 0:
            ax.set_ylim(float(x[:, 2].min()) - 0.02, -0.2)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        fig.colorbar(pc, ax=ax, shrink=0.8, label="von Mises stress [MPa]")
    fig.suptitle(f"reduced FE tire ({tm.kind}), deformed at true scale over the undeformed mesh (grey)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- static sinking on FE soil (seed ch. 5.5.4), plane-strain slab ------------------------------

class _CurveContact:
    """Frictionless two-way penalty contact of two deformable curves in the x-z plane (slab).

    Both the tire's bottom (tread nodes, one row per slab face) and the soil surface (one row
    per slab face) are height fields near the contact. Each node of one curve below (tire) /
    above (soil) the other curve, interpolated linearly at its x, is pushed out vertically by
    ``k d`` and the two nodes of the other curve's segment take ``-k d`` by the linear weights,
    so the pair forces cancel (no net force on the model) and their work is the engine's.
    """

    def __init__(self, tire_rows, soil_rows, k, depth=0.05):
        self.tire_rows = [np.asarray(r, np.int64) for r in tire_rows]
        self.soil_rows = [np.asarray(r, np.int64) for r in soil_rows]
        self.k = float(k)
        self.depth = float(depth)
        self.force = 0.0

    @staticmethod
    def _push(x, f, slave, master, k, sign, depth):
        """Slave nodes against the master curve; ``sign`` +1: slaves must stay above (tire nodes
        over the soil), -1: below (soil nodes under the tire). Returns the total |force|."""
        xm = x[master, 0]
        order = np.argsort(xm)
        m = master[order]
        xm = xm[order]
        zm = x[m, 2]
        xs = x[slave, 0]
        inside = (xs > xm[0]) & (xs < xm[-1])
        if not np.any(inside):
            return 0.0
        s = slave[inside]
        xs = xs[inside]
        j = np.clip(np.searchsorted(xm, xs) - 1, 0, len(m) - 2)
        w = (xs - xm[j]) / np.maximum(xm[j + 1] - xm[j], 1e-12)
        zc = (1 - w) * zm[j] + w * zm[j + 1]
        d = sign * (zc - x[s, 2])
        hit = (d > 0.0) & (d < depth)
        if not np.any(hit):
            return 0.0
        fz = sign * k * d[hit]
        np.add.at(f[:, 2], s[hit], fz)
        np.add.at(f[:, 2], m[j[hit]], -(1 - w[hit]) * fz)
        np.add.at(f[:, 2], m[j[hit] + 1], -w[hit] * fz)
        return float(np.abs(fz).sum())

    def apply(self, t, dt, x, v, f):
        tot = 0.0
        for tr, sr in zip(self.tire_rows, self.soil_rows):
            tot += self._push(x, f, tr, sr, self.k, +1.0, self.depth)    # tire nodes stay above the soil
            tot += self._push(x, f, sr, tr, self.k, -1.0, self.depth)    # soil nodes stay below the tire
        self.force = tot

    def energy(self):
        return {}

    def history(self):
        return {"tire_soil_contact_N": self.force}


@dataclass
class SinkingResult:
    """Static sinking of the slab tire into FE soil (:func:`static_sinking`), whole tire.

    Attributes
    ----------
    time_s, load_N, sinkage_m, deflection_m : ndarray
        Loading history: the rim load, the soil's sinkage under the tire centre (the surface node
        at x = 0, downwards positive) and the tire deflection (bottom tread node relative to the rim).
    inflation : float
    energies : dict
    fe : FEResult
    wall_s, cpu_s : float
    """

    time_s: np.ndarray
    load_N: np.ndarray
    sinkage_m: np.ndarray
    deflection_m: np.ndarray
    inflation: float
    energies: dict
    fe: object
    wall_s: float
    cpu_s: float

    def at(self, load):
        """(sinkage [m], deflection [m]) at a load [N] on the loading ramp."""
        F = np.maximum.accumulate(self.load_N)
        if not (0.0 < load <= F[-1]):
            raise KimaValueError("load", f"{load:.4g} N outside the loads reached (max {F[-1]:.4g} N)")
        return float(np.interp(load, F, self.sinkage_m)), float(np.interp(load, F, self.deflection_m))


def seed_soil_sinkage(load, inflation):
    """Soil sinkage [m] of the seed's FE tire on the chapter-5 soil, Table 5.10 (eqs. 5.18, 5.19).

    >>> round(seed_soil_sinkage(30e3, 500e3) * 1e3, 1)
    27.7
    """
    a, n = _law(inflation, "soil_sinkage")
    return (_pos("load", load, zero_ok=True) / 1e3 / a) ** (1.0 / n) * 1e-3   # seed eqs. 5.18 / 5.19


def static_sinking(inflation=500e3, load=45e3, soil=None, spec=None, soil_length=0.8, soil_depth=0.3, h_soil=0.025,
                   t_inflate=0.04, t_settle=0.03, t_load=0.4, rayleigh_alpha=20.0, gap=0.025, rim_mass=40.0,
                   t_hold=0.05, out=None, name="tire_sinking", progress=False):
    """The slab tire sinking into FE soil under a ramped rim load (seed ch. 5.5.4), plane strain.

    Half model (x >= 0, symmetry x = 0): the tire slab of :func:`tire_mesh` and a plane-strain soil
    slab of the same thickness (the tire width), bottom fixed, rollers on the sides, no gravity;
    the tire is inflated on the held rim, then the rim (free in z) is loaded with ``load`` ramped
    over ``t_load``. Tire-soil contact: :class:`_CurveContact` (frictionless, vertical).

    Parameters
    ----------
    inflation : float
        Gauge pressure [Pa].
    load : float
        Largest whole-tire load [N].
    soil : Material, optional
        Soil material (default the chapter-5 soil file, seed Tables 5.7/5.8, its own flow rule).
    spec : TireSpec, optional
    soil_length, soil_depth, h_soil : float
        Soil slab half length, depth and element size [m].
    t_inflate, t_settle, t_load : float
        Phase durations [s].
    rayleigh_alpha : float
        Mass-proportional damping [1/s].
    gap : float
        Initial gap between tread and soil [m] (must exceed the inflation growth).
    rim_mass : float
        Rim mass [kg].
    t_hold : float
        Time the full load is held at the end [s] (the last row is then static).
    out : str or Path, optional
    name : str
    progress : bool

    Returns
    -------
    SinkingResult
    """
    from .mesh import plane_strain_slab
    from .soilfile import FESoil
    p = _pos("inflation", inflation)
    F = _pos("load", load)
    tm = tire_mesh("slab", spec=spec, inflation=p)
    geo = tm.geometry
    thick = geo.width
    zs0 = -(geo.outer_radius + gap)
    nx = max(int(round(soil_length / _pos("h_soil", h_soil))), 2)
    nz = max(int(round(_pos("soil_depth", soil_depth) / h_soil)), 2)
    sm = plane_strain_slab(np.linspace(0.0, soil_length, nx + 1), np.linspace(zs0 - soil_depth, zs0, nz + 1),
                           thickness=thick)
    soil_mat = soil if soil is not None else FESoil.chapter5().material()
    nt = tm.mesh.n_nodes
    X = np.vstack([tm.mesh.X, sm.X])
    conn = np.vstack([tm.mesh.conn, sm.conn + nt])
    mats = list(tm.materials) + [soil_mat]
    emat = np.concatenate([tm.mesh.elem_mat, np.full(sm.n_elements, len(tm.materials), dtype=np.int64)])
    mesh = Mesh(X, conn, emat, plane_strain=True)
    for k in ("rim", "tread", "sym_x"):
        mesh.add_node_set(k, tm.mesh.node_sets[k])
    for k in ("zmin", "xmin", "xmax"):
        mesh.add_node_set("soil_" + k, sm.node_sets[k] + nt)
    model = FEModel(mesh, mats)
    model.roller("sym_x", "x")
    model.fix("soil_zmin")
    model.roller("soil_xmin", "x")
    model.roller("soil_xmax", "x")
    t0 = t_inflate + t_settle
    Fz = F / tm.factor
    press = InflationPressure(tm.inner_faces, lambda t: p * _smooth(t / t_inflate), factor=tm.factor)
    rim = RigidBody("rim", Plate(0.1, 0.1), position=(0.0, 0.0, 0.0),
                    motion=Motion(free=("z",), mass=_pos("rim_mass", rim_mass) / tm.factor,
                                  load=lambda t: (0.0, 0.0, -Fz * _smooth((t - t0) / t_load), 0.0, 0.0, 0.0)))
    tie = RimTie.from_mesh(rim, tm)
    tread = tm.mesh.node_sets["tread"]
    rows_t = [tread[np.abs(tm.mesh.X[tread, 1] - yy) < 1e-9] for yy in (0.0, thick)]
    top = sm.node_sets["zmax"] + nt
    rows_s = [top[np.abs(X[top, 1] - yy) < 1e-9] for yy in (0.0, thick)]
    Msoil = float(wave_modulus(np.ascontiguousarray(soil_mat.props)))
    kc = Msoil * (h_soil * thick / 2.0) / h_soil          # the soil layer's stiffness under a node (M A / h)
    contact = _CurveContact(rows_t, rows_s, kc)
    for prov in (press, tie, contact):
        model.add_provider(prov)
    sinking_probes(model, tm.mesh.X, tread, "rim", X, top)
    t_end = t0 + t_load + _pos("t_hold", t_hold, zero_ok=True)
    st = ExplicitSettings(t_end=t_end, rayleigh_alpha=rayleigh_alpha, history_interval=t_end / 300.0,
                          output_dir=out, name=name, progress=progress, png=out is not None)
    r, cpu, h, sel, deflection = run_sinking(model, st, t0)
    res = SinkingResult(time_s=h["time_s"][sel], load_N=h["rim_F_z_N"][sel] * tm.factor,
                        sinkage_m=-h["soil_centre_u_z_m"][sel], deflection_m=deflection, inflation=p,
                        energies=r.energies, fe=r, wall_s=r.wall_s, cpu_s=cpu)
    if out is not None:
        plot_sinking([res], f"{out}/{name}_sinkage.png")
    return res


def sinking_probes(model, X_tire, tread, rim, X_soil, top):
    """Add the probes of a sinking run: ``bottom`` (the lowest tread node), ``rim_nodes`` and
    ``soil_centre`` (the soil surface node nearest the axle, x = y = 0).

    ``X_tire``/``X_soil`` [m] are the coordinates ``tread``/``top`` index; ``rim`` is a node set
    name of the model.
    """
    model.probe("bottom", [int(tread[np.argmin(X_tire[tread, 2])])])
    model.probe("rim_nodes", rim)
    model.probe("soil_centre", [int(top[np.argmin(X_soil[top, 0] ** 2 + X_soil[top, 1] ** 2)])])


def run_sinking(model, settings, t0):
    """Run a sinking model with :func:`sinking_probes`.

    Returns
    -------
    (FEResult, float, dict, ndarray of bool, ndarray)
        The run, its CPU time [s], its history, the history rows with t >= ``t0`` [s], and the
        tire deflection over those rows [m] (lowest tread node against the rim, from its value at t0).
    """
    import time

    c0 = time.process_time()
    r = run(model, settings)
    cpu = time.process_time() - c0
    h = r.history
    t = h["time_s"]
    sel = t >= t0
    ub = h["bottom_u_z_m"] - h["rim_nodes_u_z_m"]
    i0 = int(np.searchsorted(t, t0))
    return r, cpu, h, sel, (ub - ub[i0])[sel]


def plot_sinking(results, path):
    """PNG: soil sinkage and tire deflection against the load, with the seed's Table 5.10 laws."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, res in enumerate(results):
        col, p = f"C{k}", res.inflation
        F = np.linspace(1e3, max(res.load_N.max(), 2e3), 60)
        ax[0].plot(res.load_N / 1e3, res.sinkage_m * 1e3, col, label=f"FE slab on chapter-5 soil, {p / 1e3:.0f} kPa")
        ax[0].plot(F / 1e3, [seed_soil_sinkage(x, p) * 1e3 for x in F], col + "--",
                   label=f"seed Table 5.10 (eq. {'5.18' if p < 6e5 else '5.19'}), {p / 1e3:.0f} kPa")
        ax[1].plot(res.load_N / 1e3, res.deflection_m * 1e3, col, label=f"FE slab on soil, {p / 1e3:.0f} kPa")
        ax[1].plot(F / 1e3, [seed_deflection(x, p) * 1e3 for x in F], col + "--",
                   label=f"seed Table 5.10 (eq. {'5.16' if p < 6e5 else '5.17'}), {p / 1e3:.0f} kPa")
    for a, yl in zip(ax, ("soil sinkage under the tire centre [mm]", "tire deflection [mm]")):
        a.set_xlabel("wheel load [kN]")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
        a.set_ylim(0, None)
    fig.suptitle("Static sinking of the reduced tire (plane-strain slab) into the chapter-5 FE soil")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
