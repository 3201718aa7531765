"""FE soil property files (TOML) -> Modified Drucker-Prager/Cap material.

A file holds one ``[fe_soil]`` table (SI keys, or the seed's units under
suffixed keys converted explicitly) and a ``[fe_soil.hardening]`` table with the
tabulated cap hardening curve.  Everything is validated on load; a missing
key, a non-number, a negative modulus, a non-monotone hardening curve or a
Poisson's ratio outside (-1, 0.5) is refused with an error naming the file and
the field.  The format is documented in ``docs/fe_materials.md``.

>>> soil = FESoil.chapter5()
>>> round(soil.youngs_modulus / 1e6, 1), round(math.degrees(soil.friction_angle), 2)   # seed Table 5.7
(50.5, 14.56)
>>> soil.material().kind
'mdpc'
"""

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .._io import DATA_DIR, read_toml
from ..errors import KimaError, KimaFileError, KimaValueError
from ..model import check_finite
from .material import NHARD, mdpc

__all__ = ["FESoil", "load_fe_soil", "FE_SOIL_FILES", "drucker_prager_from_mohr_coulomb", "MC_MATCHES",
           "mohr_coulomb_flow_stress_ratio"]

#: The shipped FE soil files (in ``solver/data/fe/``).
FE_SOIL_FILES = {"chapter5": "chapter5_soil.toml", "test_field": "test_field_soil.toml",
                 "test_field_mc": "test_field_soil_mc.toml", "test_field_fitted": "test_field_soil_fitted.toml",
                 "test_field_triaxial": "test_field_soil_triaxial.toml", "test_field_lode": "test_field_soil_lode.toml"}

#: The Mohr-Coulomb -> Drucker-Prager matches of :func:`drucker_prager_from_mohr_coulomb`.
MC_MATCHES = ("plane_strain", "triaxial_compression")

_FE_DIR = DATA_DIR / "fe"


def mohr_coulomb_flow_stress_ratio(friction_angle):
    """Flow stress ratio K = (3 - sin(phi)) / (3 + sin(phi)) [-] of a Mohr-Coulomb soil: its strength
    in triaxial extension over that in compression at the same mean pressure.

    With the cone matched on the compression meridian (``drucker_prager_from_mohr_coulomb(...,
    match="triaxial_compression")``) and ``lode_form="willam_warnke"`` the shear surface meets the
    Mohr-Coulomb hexagon on both meridians and encloses it between them (docs/fe_materials.md,
    "The Lode-angle section").

    Parameters
    ----------
    friction_angle : float
        Mohr-Coulomb phi [rad], in (0, pi/2).

    Returns
    -------
    float
        K [-], in (0.5, 1).

    >>> round(mohr_coulomb_flow_stress_ratio(math.radians(39.2)), 4)
    0.652
    """
    phi = check_finite("friction_angle", friction_angle)
    if not 0.0 < phi < 0.5 * math.pi:
        raise KimaValueError("friction_angle", f"must be in (0, pi/2) rad, got {phi}")
    return (3.0 - math.sin(phi)) / (3.0 + math.sin(phi))


def drucker_prager_from_mohr_coulomb(cohesion, friction_angle, dilatancy_angle=None, match="plane_strain"):
    """Drucker-Prager d, beta (and psi) matching Mohr-Coulomb c, phi (and psi) (SI, radians).

    The MDPC shear surface is the Drucker-Prager line q = d + p tan(beta) (K = 1, seed eq. 5.6);
    a triaxial test reports the Mohr-Coulomb c, phi. Two standard matches (docs/fe_materials.md,
    "Reading Table 6.6 as Mohr-Coulomb"):

    * ``"triaxial_compression"``: the cone through the Mohr-Coulomb compression meridian,
      tan(beta) = 6 sin(phi) / (3 - sin(phi)), d = 6 c cos(phi) / (3 - sin(phi));
    * ``"plane_strain"`` (associated-flow match): the same collapse load in plane strain,
      tan(beta) = 3 sqrt(3) tan(phi) / sqrt(9 + 12 tan^2(phi)), d = 3 sqrt(3) c / sqrt(9 + 12 tan^2(phi)).

    The dilatancy angle psi is mapped like phi (the same meridian or plane-strain relation).

    Parameters
    ----------
    cohesion : float
        Mohr-Coulomb c [Pa], >= 0.
    friction_angle : float
        Mohr-Coulomb phi [rad], in (0, pi/2).
    dilatancy_angle : float or None
        Mohr-Coulomb psi [rad], in [0, phi]; None: not mapped.
    match : str
        One of :data:`MC_MATCHES`.

    Returns
    -------
    tuple of float
        (d [Pa], beta [rad], psi_DP [rad] or None).

    >>> d, b, _ = drucker_prager_from_mohr_coulomb(10e3, math.radians(30.0), match="triaxial_compression")
    >>> round(d / 1e3, 3), round(math.tan(b), 3)      # 6 c cos30 / 2.5, 6 sin30 / 2.5
    (20.785, 1.2)
    """
    if match not in MC_MATCHES:
        raise KimaValueError("match", f"must be one of {MC_MATCHES}, got {match!r}")
    c = check_finite("cohesion", cohesion)
    phi = check_finite("friction_angle", friction_angle)
    if c < 0.0:
        raise KimaValueError("cohesion", f"must be >= 0 Pa, got {c}")
    if not 0.0 < phi < 0.5 * math.pi:
        raise KimaValueError("friction_angle", f"must be in (0, pi/2) rad, got {phi}")
    if dilatancy_angle is not None:
        dilatancy_angle = check_finite("dilatancy_angle", dilatancy_angle)
        if not 0.0 <= dilatancy_angle <= phi:
            raise KimaValueError("dilatancy_angle", f"must be in [0, friction_angle] rad, got {dilatancy_angle}")

    def slope(a):               # tan(beta) of a Mohr-Coulomb angle a, and the factor on c
        if match == "triaxial_compression":
            return 6.0 * math.sin(a) / (3.0 - math.sin(a)), 6.0 * math.cos(a) / (3.0 - math.sin(a))
        root = math.sqrt(9.0 + 12.0 * math.tan(a) ** 2)
        return 3.0 * math.sqrt(3.0) * math.tan(a) / root, 3.0 * math.sqrt(3.0) / root

    tb, fc = slope(phi)
    psi = None if dilatancy_angle is None else math.atan(slope(dilatancy_angle)[0])
    return c * fc, math.atan(tb), psi

#: suffixed key -> (SI key, factor)
_UNIT_KEYS = {
    "youngs_modulus_MPa": ("youngs_modulus", 1e6),
    "cohesion_kPa": ("cohesion", 1e3),
    "cohesion_MPa": ("cohesion", 1e6),
    "friction_angle_deg": ("friction_angle", math.pi / 180.0),
    "tension_cutoff_kPa": ("tension_cutoff", 1e3),
    "dilatancy_angle_deg": ("dilatancy_angle", math.pi / 180.0),
}
_HARD_UNIT_KEYS = {"yield_stress_MPa": ("yield_stress", 1e6), "yield_stress_kPa": ("yield_stress", 1e3)}
_REQUIRED = ("density", "youngs_modulus", "poisson", "cohesion", "friction_angle", "cap_eccentricity",
             "transition_alpha", "flow_stress_ratio", "initial_vol_plastic_strain")
_OPTIONAL = ("tension_cutoff", "flow", "dilatancy_angle", "dilatancy_cutoff", "lode_form")
#: keys that only the ``dilatancy`` flow takes (required with it)
_DILATANCY = ("dilatancy_angle", "dilatancy_cutoff")
_TEXT = ("name", "source", "notes")


@dataclass(frozen=True)
class FESoil:
    """Parameters of a Modified Drucker-Prager/Cap FE soil (SI).

    Parameters
    ----------
    density : float
        [kg/m^3].
    youngs_modulus : float
        E [Pa].
    poisson : float
        nu [-], in (-1, 0.5).
    cohesion : float
        d [Pa] of the shear surface (seed eq. 5.6 "c").
    friction_angle : float
        beta [rad] of the shear surface (seed eq. 5.6).
    cap_eccentricity : float
        R [-] (seed eq. 5.7).
    transition_alpha : float
        alpha [-] of the transition surface.
    flow_stress_ratio : float
        K [-]: strength in triaxial extension over that in compression (seed eq. 5.8 with
        ``lode_form="seed"``).
    initial_vol_plastic_strain : float
        eps_vol^pl|0 [-], the initial cap position on the hardening curve.
    hardening_strain : tuple of float
        Volumetric plastic strains of the hardening curve [-], increasing.
    hardening_yield_stress : tuple of float
        Hydrostatic compression yield stresses p_b [Pa], non-decreasing.
    tension_cutoff : float or None
        Hydrostatic tensile strength T [Pa]; None: the apex d / tan(beta).
    flow : str
        ``"abaqus"``, ``"associated"`` or ``"dilatancy"`` (docs/fe_materials.md).
    dilatancy_angle : float or None
        psi [rad] in [0, beta] of the ``dilatancy`` flow (used only by it).
    dilatancy_cutoff : float or None
        eps_dil [-] > 0, or ``math.inf`` (no cut-off), of the ``dilatancy`` flow
        (used only by it): shear dilation stops once the volumetric plastic
        strain reaches -eps_dil.
    lode_form : str
        Deviatoric section of the shear surface: ``"seed"`` (seed eq. 5.8, K in [0.778, 1]) or
        ``"willam_warnke"`` (K in [0.5, 1]; docs/fe_materials.md, "The Lode-angle section").
    name, source, notes : str
        Label and provenance.
    """

    density: float
    youngs_modulus: float
    poisson: float
    cohesion: float
    friction_angle: float
    cap_eccentricity: float
    transition_alpha: float
    flow_stress_ratio: float
    initial_vol_plastic_strain: float
    hardening_strain: tuple
    hardening_yield_stress: tuple
    tension_cutoff: float = None
    flow: str = "abaqus"
    dilatancy_angle: float = None
    dilatancy_cutoff: float = None
    lode_form: str = "seed"
    name: str = "fe_soil"
    source: str = ""
    notes: str = field(default="", compare=False)

    def __post_init__(self):
        for n in _REQUIRED:
            v = getattr(self, n)
            if isinstance(v, bool):
                raise KimaValueError(n, f"must be a number, got {v!r}")
            object.__setattr__(self, n, check_finite(n, v))
        for n in ("density", "youngs_modulus"):
            if getattr(self, n) <= 0.0:
                raise KimaValueError(n, f"must be > 0, got {getattr(self, n)}")
        if self.tension_cutoff is not None:
            if isinstance(self.tension_cutoff, bool):
                raise KimaValueError("tension_cutoff", f"must be a number, got {self.tension_cutoff!r}")
            object.__setattr__(self, "tension_cutoff", check_finite("tension_cutoff", self.tension_cutoff))
        for n in _DILATANCY:
            v = getattr(self, n)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise KimaValueError(n, f"must be a number, got {v!r}")
        for n, key in (("hardening_strain", "hardening.vol_plastic_strain"),
                       ("hardening_yield_stress", "hardening.yield_stress")):
            v = getattr(self, n)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
                raise KimaValueError(key, f"must be a list of numbers, got {v!r}")
            vals = []
            for i, x in enumerate(v):
                if isinstance(x, bool):
                    raise KimaValueError(f"{key}[{i}]", f"must be a number, got {x!r}")
                vals.append(check_finite(f"{key}[{i}]", x))
            object.__setattr__(self, n, tuple(vals))
        if any(x < 0.0 for x in self.hardening_yield_stress):
            i = next(i for i, x in enumerate(self.hardening_yield_stress) if x < 0.0)
            raise KimaValueError(f"hardening.yield_stress[{i}]", "must be >= 0 Pa")
        if self.cohesion < 0.0:
            raise KimaValueError("cohesion", f"must be >= 0 Pa, got {self.cohesion}")
        # the remaining checks (ranges, monotone curve, p_b > R d) are the constructor's
        self._build()

    def _build(self):
        names = {"E": "youngs_modulus", "nu": "poisson", "rho": "density", "beta": "friction_angle",
                 "R": "cap_eccentricity", "alpha": "transition_alpha", "K": "flow_stress_ratio",
                 "eps_vol0": "initial_vol_plastic_strain"}
        try:
            return mdpc(E=self.youngs_modulus, nu=self.poisson, rho=self.density, cohesion=self.cohesion,
                        beta=self.friction_angle, R=self.cap_eccentricity, alpha=self.transition_alpha,
                        hardening_strain=self.hardening_strain, hardening_pb=self.hardening_yield_stress,
                        K=self.flow_stress_ratio, eps_vol0=self.initial_vol_plastic_strain,
                        tension_cutoff=self.tension_cutoff, flow=self.flow, lode_form=self.lode_form,
                        name=self.name,
                        **self._dilatancy_kw())
        except KimaValueError as exc:
            f = exc.field
            f = names.get(f, f).replace("hardening_pb", "hardening.yield_stress") \
                .replace("hardening_strain", "hardening.vol_plastic_strain")
            raise KimaValueError(f, str(exc).split(": ", 1)[1]) from None

    def _dilatancy_kw(self):
        """The dilatancy parameters for the constructor: only with the ``dilatancy`` flow (a soil
        switched to another flow with :meth:`replace` keeps them for switching back)."""
        if self.flow != "dilatancy":
            return {}
        return {"dilatancy_angle": self.dilatancy_angle, "dilatancy_cutoff": self.dilatancy_cutoff}

    def material(self):
        """The MDPC :class:`~solver.fe.material.Material` of this soil."""
        return self._build()

    def replace(self, **changes):
        """Return a copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path):
        """Read and validate an FE soil file (see the module docstring)."""
        return load_fe_soil(path)

    @classmethod
    def chapter5(cls):
        """The chapter-5 FE soil, seed Tables 5.7 and 5.8 (``data/fe/chapter5_soil.toml``)."""
        return load_fe_soil(_FE_DIR / FE_SOIL_FILES["chapter5"])

    @classmethod
    def test_field_mc(cls):
        """The test-field soil with Table 6.6's c, phi read as Mohr-Coulomb and matched in plane
        strain (``data/fe/test_field_soil_mc.toml``, docs/fe_materials.md)."""
        return load_fe_soil(_FE_DIR / FE_SOIL_FILES["test_field_mc"])

    @classmethod
    def test_field_fitted(cls):
        """The Mohr-Coulomb test-field soil with its cap fitted to the static sinking tests of seed
        ch. 6.4.1 (``data/fe/test_field_soil_fitted.toml``, docs/fe_materials.md)."""
        return load_fe_soil(_FE_DIR / FE_SOIL_FILES["test_field_fitted"])

    @classmethod
    def test_field(cls):
        """The test-field soil, seed Table 6.6 with the documented hardening choice
        (``data/fe/test_field_soil.toml``)."""
        return load_fe_soil(_FE_DIR / FE_SOIL_FILES["test_field"])

    def to_toml(self, path):
        """Write this soil as an FE soil file in SI keys."""
        import tomli_w

        top = {k: getattr(self, k) for k in _REQUIRED}
        if self.tension_cutoff is not None:
            top["tension_cutoff"] = self.tension_cutoff
        top["flow"] = self.flow
        top["lode_form"] = self.lode_form
        top.update({k: float(v) for k, v in self._dilatancy_kw().items()})
        for k in _TEXT:
            if getattr(self, k):
                top[k] = getattr(self, k)
        top["hardening"] = {"vol_plastic_strain": list(self.hardening_strain),
                            "yield_stress": list(self.hardening_yield_stress)}
        with open(path, "wb") as fh:
            tomli_w.dump({"fe_soil": top}, fh)


def _convert(table, unit_keys, allowed, path, where):
    out = {}
    for key, value in table.items():
        if key in unit_keys:
            si, factor = unit_keys[key]
            if si in table or si in out:
                raise KimaFileError(f"{path}: both {where}{key!r} and {where}{si!r} given")
            if isinstance(value, list):
                out[si] = [_num(f"{where}{key}[{i}]", v, path) * factor for i, v in enumerate(value)]
            else:
                out[si] = _num(f"{where}{key}", value, path) * factor
        elif key in allowed:
            out[key] = value
        else:
            raise KimaFileError(f"{path}: unknown key {where}{key!r}")
    return out


def _num(name, value, path):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _file_error(path, name, f"must be a number, got {value!r}")
    try:
        return check_finite(name, value)
    except KimaValueError as exc:
        raise _file_error(path, name, str(exc).split(": ", 1)[1]) from None


def _file_error(path, fieldname, message):
    err = KimaFileError(f"{path}: {fieldname}: {message}")
    err.field = fieldname
    return err


def load_fe_soil(path):
    """Load and validate an FE soil property file.

    Parameters
    ----------
    path : str or Path
        TOML file with an ``[fe_soil]`` table (a bare shipped name such as
        ``"chapter5_soil.toml"`` is looked up in ``solver/data/fe/``).

    Returns
    -------
    FESoil

    Raises
    ------
    KimaFileError
        File missing or not TOML, a key missing, unknown or given twice, or a
        value invalid; the message names the file and the field (``.field``).
    """
    path = Path(path)
    if not path.is_file() and not path.is_absolute() and (_FE_DIR / path).is_file():
        path = _FE_DIR / path
    data = read_toml(path, "FE soil file")
    if "fe_soil" not in data or not isinstance(data["fe_soil"], dict):
        raise _file_error(path, "fe_soil", "missing [fe_soil] table")
    top = dict(data["fe_soil"])
    unknown = set(data) - {"fe_soil"}
    if unknown:
        raise KimaFileError(f"{path}: unknown table(s) {sorted(unknown)}")
    hard = top.pop("hardening", None)
    if not isinstance(hard, dict):
        raise _file_error(path, "hardening", "missing [fe_soil.hardening] table")
    kw = _convert(top, _UNIT_KEYS, set(_REQUIRED) | set(_OPTIONAL) | set(_TEXT), path, "")
    hk = _convert(hard, _HARD_UNIT_KEYS, {"vol_plastic_strain", "yield_stress"}, path, "hardening.")
    for k in _REQUIRED:
        if k not in kw:
            raise _file_error(path, k, "missing key (SI, or the seed-unit key with its suffix)")
        kw[k] = _num(k, kw[k], path)
    if "tension_cutoff" in kw:
        kw["tension_cutoff"] = _num("tension_cutoff", kw["tension_cutoff"], path)
    for k in _TEXT + ("flow", "lode_form"):
        if k in kw and not isinstance(kw[k], str):
            raise _file_error(path, k, f"must be a string, got {kw[k]!r}")
    if "dilatancy_angle" in kw:
        kw["dilatancy_angle"] = _num("dilatancy_angle", kw["dilatancy_angle"], path)
    if "dilatancy_cutoff" in kw:
        v = kw["dilatancy_cutoff"]
        inf = isinstance(v, float) and math.isinf(v) and v > 0
        kw["dilatancy_cutoff"] = v if inf else _num("dilatancy_cutoff", v, path)
    flow = kw.get("flow", "abaqus")
    for k in _DILATANCY:
        if flow == "dilatancy" and k not in kw:
            raise _file_error(path, k, "missing key: required with flow = \"dilatancy\"")
        if flow != "dilatancy" and k in kw:
            raise _file_error(path, k, f"only taken with flow = \"dilatancy\" (flow = {flow!r})")
    for k in ("vol_plastic_strain", "yield_stress"):
        if k not in hk:
            raise _file_error(path, f"hardening.{k}", "missing key")
        if not isinstance(hk[k], list):
            raise _file_error(path, f"hardening.{k}", f"must be a list of numbers, got {hk[k]!r}")
        if not 2 <= len(hk[k]) <= NHARD:
            raise _file_error(path, f"hardening.{k}", f"needs 2 to {NHARD} points, got {len(hk[k])}")
        hk[k] = [_num(f"hardening.{k}[{i}]", v, path) for i, v in enumerate(hk[k])]
    try:
        return FESoil(hardening_strain=hk["vol_plastic_strain"], hardening_yield_stress=hk["yield_stress"], **kw)
    except KimaValueError as exc:
        raise _file_error(path, exc.field, str(exc).split(": ", 1)[1]) from None
    except KimaError:
        raise
