"""Tire, soil and model-configuration dataclasses (SI units throughout).

The seed's tables use kPa, mm, kN and degrees; the presets here convert them
explicitly, and :meth:`Soil.from_toml` accepts the seed's units only under
suffixed keys (``kc_kPa``, ``phi_deg``, ``Kx_mm`` ...).

>>> soil = Soil.upland_sandy_loam()
>>> round(soil.kphi)          # seed Table 4.2: 1418 kPa/m^n
1418000
>>> round(math.degrees(soil.phi), 1)
39.4
>>> Tire.bridgestone_10_00_20().r
0.531
"""

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path


from ._io import DATA_DIR, read_toml
from .contract import Mode
from .errors import KimaFileError, KimaValueError

__all__ = ["Tire", "Soil", "ModelConfig", "MODES", "check_finite", "tire_secant_stiffness", "PRESSURE_LAW_LOAD",
           "TEST_FIELD_FILE"]

#: Package data file (in ``solver/data/``) of the ``test_field`` soil preset: the project's deep FE
#: calibration of the test field (:meth:`Soil.test_field`, docs/model.md "Soil presets").
TEST_FIELD_FILE = "soil_test_field_fe_deep.toml"

#: Modes of a dynamic tire by name and the FMU ``mode`` code (:class:`solver.contract.Mode`;
#: ``"auto"`` exists for steady states only).
MODES = {m.label: int(m) for m in (Mode.RIGID, Mode.DEFORMABLE, Mode.MF)}

#: Conversions accepted in property files: suffixed key -> (SI key, factor).
_SOIL_UNIT_KEYS = {
    "kc_kPa": ("kc", 1e3),          # kPa/m^(n-1) -> Pa/m^(n-1)
    "kphi_kPa": ("kphi", 1e3),      # kPa/m^n -> Pa/m^n
    "c_kPa": ("c", 1e3),            # kPa -> Pa
    "phi_deg": ("phi", math.pi / 180.0),
    "Kx_mm": ("Kx", 1e-3),
    "Ky_mm": ("Ky", 1e-3),
    "cs_kNs_per_m": ("cs", 1e3),    # kN s/m -> N s/m
    "ku_kPa_per_m": ("ku", 1e3),    # kPa/m -> Pa/m
}
_TIRE_UNIT_KEYS = {
    "Kt_kN_per_m": ("Kt", 1e3),
    "Dt_kNs_per_m": ("Dt", 1e3),
    "inflation_pressure_kPa": ("inflation_pressure", 1e3),
    "carcass_pressure_kPa": ("carcass_pressure", 1e3),
    "r_mm": ("r", 1e-3),
    "b_mm": ("b", 1e-3),
}


def check_finite(name, value):
    """Return ``float(value)``; raise :class:`KimaValueError` naming ``name`` if not finite.

    Only numbers are accepted: a string (``"1.4e6"``) or a bool is an error, not converted.

    >>> check_finite("kphi", "1.4e6")
    Traceback (most recent call last):
    ...
    solver.errors.KimaValueError: kphi: must be a number, got '1.4e6' (a str)
    """
    if isinstance(value, (str, bytes, bool)):
        raise KimaValueError(name, f"must be a number, got {value!r} (a {type(value).__name__})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise KimaValueError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise KimaValueError(name, f"must be finite, got {v}")
    return v


def _positive(name, v):
    if v <= 0.0:
        raise KimaValueError(name, f"must be > 0, got {v}")


def _nonneg(name, v):
    if v < 0.0:
        raise KimaValueError(name, f"must be >= 0, got {v}")


def _check_ranges(obj, ranges):
    """Check each field of ``obj`` against its physical range ``{field: (lo, hi, unit)}``.

    ``lo`` is exclusive for a positive quantity (``lo == 0`` and listed in ``_POSITIVE``),
    inclusive otherwise; ``hi`` is inclusive.  The ranges are wide (they admit every tire
    and soil of the literature and the limit studies of the tests) and exist to refuse
    impossible values, such as a width given in mm where m is meant.
    """
    for name, (lo, hi, unit) in ranges.items():
        v = getattr(obj, name)
        if not lo <= v <= hi or (lo == 0.0 and name in _POSITIVE and v == 0.0):
            left = "(" if lo == 0.0 and name in _POSITIVE else "["
            raise KimaValueError(name, f"must be in {left}{lo:g}, {hi:g}] {unit}, got {v:g}")


#: Fields that must be > 0 (the others of the range tables may be 0).
_POSITIVE = {"r", "b", "Kt", "mass", "Iy", "Ix", "Iz", "n", "Kx", "Ky", "ku", "v_eps", "h_max",
             "memory_dx"}

#: Physical ranges of the tire parameters: field -> (lo, hi, unit), docs/model.md "Parameter ranges".
TIRE_RANGES = {
    "r": (0.0, 5.0, "m"), "b": (0.0, 5.0, "m"), "Kt": (0.0, 1e9, "N/m"), "Dt": (0.0, 1e8, "N s/m"),
    "mass": (0.0, 1e5, "kg"), "Iy": (0.0, 1e5, "kg m^2"), "Ix": (0.0, 1e5, "kg m^2"),
    "Iz": (0.0, 1e5, "kg m^2"), "inflation_pressure": (0.0, 1e7, "Pa"),
    "carcass_pressure": (0.0, 1e7, "Pa"),
}
#: Physical ranges of the soil parameters (phi, kr, c1, c2 have their own checks).
SOIL_RANGES = {
    "kc": (-1e9, 1e9, "Pa/m^(n-1)"), "kphi": (-1e10, 1e10, "Pa/m^n"), "n": (0.0, 3.0, "-"),
    "c": (0.0, 1e7, "Pa"), "Kx": (0.0, 1e3, "m"), "Ky": (0.0, 1e3, "m"), "cs": (0.0, 1e7, "N s/m"),
    "ku": (0.0, 1e12, "Pa/m"),
}
#: Ranges of the numerical options of :class:`ModelConfig`.
CONFIG_RANGES = {
    "v_eps": (0.0, 10.0, "m/s"), "h_max": (0.0, 1.0, "s"), "memory_dx": (0.0, 1.0, "m"),
    "relaxation_length": (0.0, 100.0, "m"), "relaxation_length_lateral": (0.0, 100.0, "m"),
}


def _read_toml(path, section):
    data = read_toml(path, "file")
    if section in data and isinstance(data[section], dict):
        data = data[section]
    return data


def _convert(data, unit_keys, allowed, path):
    out = {}
    for key, value in data.items():
        if key in ("name", "source", "notes", "base"):
            if not isinstance(value, str):
                raise KimaFileError(f"{path}: {key!r} must be a string, got {value!r}")
            out[key] = value
            continue
        if key not in unit_keys and key not in allowed:
            raise KimaFileError(f"{path}: unknown key {key!r}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise KimaFileError(f"{path}: {key!r} must be a number, got {value!r} "
                                f"({type(value).__name__}; write 1.4e6, not \"1.4e6\")")
        if key in unit_keys:
            si, factor = unit_keys[key]
            if si in data or si in out:
                raise KimaFileError(f"{path}: both {key!r} and {si!r} given")
            out[si] = check_finite(key, value) * factor
        else:
            out[key] = value
    return out


#: Wheel load [N] at which :meth:`Tire.at_pressure` takes the secant stiffness by default.
PRESSURE_LAW_LOAD = 30e3


def _deflection_laws():
    """Seed Table 5.10 deflection laws {pressure [Pa]: (a [kN/mm^n], n)} (FE tire)."""
    from .seed_data import power_laws

    return {w.inflation_Pa: (w.a, w.n) for w in power_laws()
            if w.source == "fe_table_5.10" and w.x == "tire_deflection"}


def tire_secant_stiffness(inflation_pressure, load):
    """Secant carcass stiffness F / delta [N/m] of the seed's FE tire (Table 5.10).

    delta [mm] = (F [kN] / a)^(1/n), seed eqs. (5.16) (500 kPa) and (5.17) (700 kPa).

    Parameters
    ----------
    inflation_pressure : float
        [Pa], 500e3 or 700e3 (within 1 Pa); other pressures raise ``KimaValueError``.
    load : float
        Wheel load F [N], > 0.

    >>> round(tire_secant_stiffness(700e3, 34e3) / 1e3)
    1879
    """
    laws = _deflection_laws()
    key = min(laws, key=lambda q: abs(q - inflation_pressure))
    if abs(key - inflation_pressure) > 1.0:
        raise KimaValueError("inflation_pressure", f"the tire's pressure law (seed Table 5.10) exists for "
                                                   f"{sorted(laws)} Pa only, got {inflation_pressure}")
    a, n = laws[key]
    delta_mm = (load / 1e3 / a) ** (1.0 / n)  # seed eqs. (5.16), (5.17)
    return load / (delta_mm * 1e-3)


def _from_file(cls, path, section, unit_keys, presets):
    """Build ``cls`` from a property file: complete, or ``base = "<preset>"`` plus changes.

    Every physical field must be given (SI key or its seed-unit key) unless the file names the
    preset it changes with ``base``; a missing key is never filled in silently.
    """
    data = _read_toml(path, section)
    allowed = {f.name for f in fields(cls)} - {"name"}
    kw = _convert(data, unit_keys, allowed, path)
    kw.pop("source", None), kw.pop("notes", None)
    base = kw.pop("base", None)
    if base is not None:
        if base not in presets:
            raise KimaFileError(f"{path}: base must be one of {sorted(presets)}, got {base!r}")
        obj = presets[base]()
        if cls is Tire and "inflation_pressure" in kw and not {"Kt", "Dt"} <= set(kw):
            obj = obj.at_pressure(kw["inflation_pressure"])    # the preset's pressure law (K_t, D_t)
        return obj.replace(**kw)
    missing = [f for f in sorted(allowed, key=[g.name for g in fields(cls)].index) if f not in kw]
    if missing:
        raise KimaFileError(
            f"{path}: missing key(s) {', '.join(missing)} in [{section}]: a property file gives every "
            f"parameter, or names the preset it changes, e.g. base = {sorted(presets)[0]!r}")
    kw.setdefault("name", Path(path).stem)
    return cls(**kw)


@dataclass(frozen=True)
class Tire:
    """Tire parameters (SI).

    Parameters
    ----------
    r : float
        Unloaded radius [m].
    b : float
        Tire width [m].
    Kt : float
        Vertical carcass stiffness [N/m] (eq. 4.17).
    Dt : float
        Vertical carcass damping [N s/m] (eq. 4.17).
    mass : float
        Tire and rim mass [kg].
    Iy : float
        Spin inertia [kg m^2].
    Ix, Iz : float
        Tilt and yaw inertia [kg m^2].
    inflation_pressure : float
        Inflation pressure p_i [Pa] (used by Wong's mode selection, eq. 2.38,
        and by MF table look-up).
    carcass_pressure : float
        Carcass stiffness pressure p_c [Pa] (eq. 2.38/2.39).
    rim_radius : float
        Rim flange radius [m]; the deflection is clamped at ``r - rim_radius``.
    name : str
        Label.
    """

    r: float = 0.531
    b: float = 0.28
    Kt: float = 1050e3
    Dt: float = 48.6e3
    mass: float = 95.0
    Iy: float = 12.434
    Ix: float = 6.976
    Iz: float = 6.976
    inflation_pressure: float = 700e3
    carcass_pressure: float = 0.0
    rim_radius: float = 0.254
    name: str = "custom"

    def __post_init__(self):
        for f in fields(self):
            if f.name == "name":
                continue
            object.__setattr__(self, f.name, check_finite(f.name, getattr(self, f.name)))
        for n in ("r", "b", "Kt", "mass", "Iy", "Ix", "Iz"):
            _positive(n, getattr(self, n))
        for n in ("Dt", "inflation_pressure", "carcass_pressure"):
            _nonneg(n, getattr(self, n))
        _check_ranges(self, TIRE_RANGES)
        if not 0.0 < self.rim_radius < self.r:
            raise KimaValueError("rim_radius", f"must be in (0, r={self.r}), got {self.rim_radius}")

    @property
    def max_deflection(self):
        """Largest carcass deflection before the rim [m]."""
        return self.r - self.rim_radius

    @classmethod
    def bridgestone_10_00_20(cls, inflation_pressure=700e3, load=None):
        """Bridgestone 10.00-20 bias tire, seed Table 4.1 (measured at 700 kPa).

        Table 4.1 labels the inertias kg mm^2; the values are kg m^2.  The rim
        radius (20 in rim, 0.254 m) is the tire size's nominal rim, not a seed value.
        At another inflation pressure K_t and D_t follow the pressure law of
        :meth:`at_pressure` (seed Table 5.10; 500 and 700 kPa).

        Parameters
        ----------
        inflation_pressure : float
            Inflation pressure [Pa]: 700e3 (Table 4.1) or 500e3.
        load : float, optional
            Wheel load [N] at which the secant stiffness is taken (default
            :data:`PRESSURE_LAW_LOAD`).
        """
        t = cls(r=0.531, b=0.28, Kt=1050e3, Dt=48.6e3, mass=95.0, Iy=12.434, Ix=6.976,
                Iz=6.976, inflation_pressure=700e3, name="bridgestone_10.00-20")
        return t.at_pressure(inflation_pressure, load)

    def at_pressure(self, inflation_pressure, load=None):
        """This tire at another inflation pressure: K_t, D_t from the seed's deflection laws.

        The seed gives K_t, D_t at 700 kPa only (Table 4.1); its FE tire gives the
        deflection law F [kN] = a delta[mm]^n at 500 and 700 kPa (Table 5.10, eqs.
        5.16/5.17, ``sinkage_power_laws.csv``).  The ratio of the secant stiffnesses
        F / delta at the wheel load scales this tire's values (docs/gap.md, "pressure"):
        K_t(p) = K_t(p0) s_p(W) / s_p0(W), D_t(p) = D_t(p0) sqrt(K_t(p) / K_t(p0))
        (same damping ratio; an assumption, the seed has no D_t at 500 kPa), p0 this
        tire's ``inflation_pressure``.  Identity when p = p0.

        Parameters
        ----------
        inflation_pressure : float
            New inflation pressure [Pa]; the law exists at 500e3 and 700e3 only.
        load : float, optional
            Wheel load [N] of the secant (default :data:`PRESSURE_LAW_LOAD`, the middle
            of the FE fits' 20-40 kN range; K_t changes by < 3 % over that range).

        Returns
        -------
        Tire

        >>> t = Tire.bridgestone_10_00_20()
        >>> round(t.at_pressure(500e3, 34e3).Kt / 1e3)
        773
        >>> t.at_pressure(700e3) == t
        True
        """
        p = check_finite("inflation_pressure", inflation_pressure)
        W = check_finite("load", PRESSURE_LAW_LOAD if load is None else load)
        if W <= 0.0:
            raise KimaValueError("load", f"must be > 0 N, got {W}")
        if abs(p - self.inflation_pressure) <= 1.0:
            return self
        ratio = tire_secant_stiffness(p, W) / tire_secant_stiffness(self.inflation_pressure, W)
        return self.replace(inflation_pressure=p, Kt=self.Kt * ratio, Dt=self.Dt * math.sqrt(ratio))

    def replace(self, **changes):
        """Return a copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path):
        """Read a tire from a TOML file (``[tire]`` table or top level).

        The file gives every parameter (as :meth:`to_toml` writes it), or names the preset it
        changes with ``base = "bridgestone_10_00_20"``; values are numbers (not strings).
        A missing or unknown key is a :class:`KimaFileError` naming it.
        """
        return _from_file(cls, path, "tire", _TIRE_UNIT_KEYS,
                          {"bridgestone_10_00_20": cls.bridgestone_10_00_20})

    def to_toml(self, path):
        """Write the tire to ``path`` as a ``[tire]`` table in SI units."""
        _write_toml(path, "tire", dataclasses.asdict(self))


@dataclass(frozen=True)
class Soil:
    """Soil parameters of the KIMA model (SI).

    Parameters
    ----------
    kc : float
        Cohesive modulus [Pa/m^(n-1)] (eq. 2.11).
    kphi : float
        Frictional modulus [Pa/m^n] (eq. 2.11).
    n : float
        Sinkage exponent [-].
    c : float
        Cohesion [Pa] (eq. 2.20).
    phi : float
        Internal friction angle [rad], in (0, pi/2).
    Kx, Ky : float
        Longitudinal and lateral shear deformation moduli [m] (eqs. 4.9, 4.10).
    cs : float
        Soil damping coefficient [N s/m] (eq. 4.3).
    kr : float
        Exit-sinkage ratio [-] in [0, 1] (eq. 4.6).
    c1, c2 : float
        Position of the maximum radial stress, theta_m = theta_1 (c1 + c2 i) (eq. 2.23).
    ku : float
        Unloading/reloading modulus [Pa/m] (Wong, eq. 2.14).
    reload_damping : float
        Damping factor c_h [s/m] of the soil on its unloading/reloading line
        (eq. 2.14): sigma = line (1 + c_h v_n) for the soil's vertical compression
        rate v_n on the contact normal (the contact law of Hunt and Crossley), so unloading and reloading do
        not retrace each other and every cycle dissipates energy (docs/model.md
        "Soil hysteresis", not in the seed).  0 is the seed's elastic line.
    reload_ratio : float
        Reload stiffness ratio rho [-] in (0, 1] of the two-slope reload loop
        (rate-independent hysteresis, docs/model.md "Soil hysteresis: the two-slope reload
        loop", not in the seed): a column unloads on the eq. (2.14) line (k_u) and reloads on
        a secant to the point where it left the virgin curve, of modulus down to rho k_u, so a
        load-unload-reload cycle that lifts off dissipates (1/rho - 1) times the line's elastic
        energy at any rate.  1 is the seed's line (bit for bit); property-file key
        ``reload_ratio``.
    name : str
        Label.
    """

    kc: float = 65.5e3
    kphi: float = 1418e3
    n: float = 0.97
    c: float = 2.2e3
    phi: float = math.radians(39.4)
    Kx: float = 0.061
    Ky: float = 0.020
    cs: float = 280.0
    kr: float = 0.15
    c1: float = 0.40
    c2: float = 0.15
    ku: float = 3.0e7
    reload_damping: float = 0.5
    reload_ratio: float = 1.0
    name: str = "custom"

    def __post_init__(self):
        for f in fields(self):
            if f.name == "name":
                continue
            object.__setattr__(self, f.name, check_finite(f.name, getattr(self, f.name)))
        for n in ("n", "Kx", "Ky", "ku"):
            _positive(n, getattr(self, n))
        for n in ("c", "cs", "reload_damping"):
            _nonneg(n, getattr(self, n))
        _check_ranges(self, SOIL_RANGES)
        # kc / b + kphi > 0 needs the tire width b: checked where tire and soil meet
        # (solver.kima.pack_params); kc alone may be negative (Bekker fits of some soils)
        if not 0.0 < self.phi < 0.5 * math.pi:
            raise KimaValueError("phi", f"must be in (0, pi/2) rad, got {self.phi}")
        if not 0.0 <= self.kr <= 1.0:
            raise KimaValueError("kr", f"must be in [0, 1], got {self.kr}")
        if not 0.0 <= self.c1 < 1.0:
            raise KimaValueError("c1", f"must be in [0, 1), got {self.c1}")
        if abs(self.c2) >= 1.0:
            raise KimaValueError("c2", f"must be in (-1, 1), got {self.c2}")
        if not 0.0 < self.reload_ratio <= 1.0:
            raise KimaValueError("reload_ratio", f"must be in (0, 1], got {self.reload_ratio}")

    def k_eq(self, b):
        """Bekker modulus kc/b + kphi [Pa/m^n] for a contact of width ``b`` [m]."""
        return self.kc / b + self.kphi

    @classmethod
    def upland_sandy_loam(cls, **overrides):
        """Upland sandy loam, seed Table 4.2 (after Wong).

        k_r, c1, c2 and k_u are not in the seed: documented defaults
        (``docs/model.md``).  ``overrides`` replace any field.
        """
        base = dict(kc=65.5e3, kphi=1418e3, n=0.97, c=2.2e3, phi=math.radians(39.4),
                    Kx=0.061, Ky=0.020, cs=280.0, name="upland_sandy_loam")
        base.update(overrides)
        return cls(**base)

    @classmethod
    def upland_sandy_loam_identified(cls, **overrides):
        """Table 4.2 soil with k_r, c1, c2 identified against the seed's own results.

        Read from the package file ``data/soil_upland_sandy_loam_identified.toml``,
        written by ``kima model identify`` (see ``docs/reproduction.md``).
        """
        soil = cls.from_toml(DATA_DIR / "soil_upland_sandy_loam_identified.toml")
        return soil.replace(**overrides) if overrides else soil

    @classmethod
    def test_field(cls, **overrides):
        """The test-field sandy clay: the project's own deep FE calibration (docs/fe_calibration.md).

        Read from the package file ``data/soil_test_field_fe_deep.toml``, written by
        ``kima fe calibrate --deep`` on the seed's Table 6.6 FE soil (its ``source`` and
        ``notes`` say how); ``name`` is set to ``"test_field"``, the preset's name.  Why this
        and not the seed's Tables 7.1/7.2: docs/model.md "Soil presets";
        :meth:`test_field_seed` keeps the seed's values.  ``overrides`` replace any field.

        >>> Soil.test_field().name
        'test_field'
        >>> Soil.test_field() == Soil.from_toml(DATA_DIR / TEST_FIELD_FILE).replace(name="test_field")
        True
        """
        soil = cls.from_toml(DATA_DIR / TEST_FIELD_FILE).replace(name="test_field")
        return soil.replace(**overrides) if overrides else soil

    @classmethod
    def test_field_seed(cls, **overrides):
        """The seed's own calibration of the test-field soil (FE bevameter and shear box,
        seed Tables 7.1, 7.2; k_r, c1, c2, k_u the project defaults)."""
        base = dict(kc=51.6e3, kphi=1358.7e3, n=0.882, c=5.8e3, phi=math.radians(21.6),
                    Kx=0.0437, Ky=0.0437, cs=412.6, name="test_field_seed")
        base.update(overrides)
        return cls(**base)

    def replace(self, **changes):
        """Return a copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path):
        """Read a soil from a TOML file (``[soil]`` table or top level).

        SI keys (``kc``, ``phi`` in rad, ...) or the seed's units under the
        suffixed keys ``kc_kPa``, ``kphi_kPa``, ``c_kPa``, ``phi_deg``,
        ``Kx_mm``, ``Ky_mm``, ``cs_kNs_per_m``, ``ku_kPa_per_m``.
        The file gives every parameter (as :meth:`to_toml` writes it), or names the preset it
        changes with ``base = "upland_sandy_loam"`` (or ``"upland_sandy_loam_identified"``,
        ``"test_field"``, ``"test_field_seed"``); values are numbers, not strings.  A missing key, a key given
        both ways, an unknown key or a string value is a :class:`KimaFileError` naming it.
        """
        return _from_file(cls, path, "soil", _SOIL_UNIT_KEYS, cls.presets())

    @classmethod
    def presets(cls):
        """The soil presets by name (the one list the files, scenarios and commands accept).

        >>> sorted(Soil.presets())
        ['test_field', 'test_field_seed', 'upland_sandy_loam', 'upland_sandy_loam_identified']
        """
        return {"upland_sandy_loam": cls.upland_sandy_loam, "test_field": cls.test_field,
                "test_field_seed": cls.test_field_seed,
                "upland_sandy_loam_identified": cls.upland_sandy_loam_identified}

    def to_toml(self, path, source=None):
        """Write the soil to ``path`` as a ``[soil]`` table in SI units.

        Parameters
        ----------
        path : str or Path
            Output file.
        source : str, optional
            Provenance (e.g. ``"fe:bevameter run 3f2a"``), written as ``source``.
        """
        d = dataclasses.asdict(self)
        if source:
            d["source"] = source
        _write_toml(path, "soil", d)


def _write_toml(path, section, mapping):
    import tomli_w

    with open(path, "wb") as fh:
        tomli_w.dump({section: mapping}, fh)


@dataclass(frozen=True)
class ModelConfig:
    """Numerical and modelling options of the KIMA contact.

    Parameters
    ----------
    mode : str
        ``"rigid"``, ``"deformable"`` or ``"auto"`` (Wong's critical pressure, eq. 2.38).
    soil_damping : bool
        Include the soil damping stress sigma_d (eq. 4.3).
    n_quad : int
        Gauss-Legendre points per contact region (front and rear).
    braking : str
        ``"seed"`` (eq. 4.7 with i = R w / v - 1) or ``"exact"`` (v / w = R / (1 + i)).
    v_eps : float
        Speed [m/s] below which the contact blends to the static, symmetric one.
    h_max : float
        Largest internal time step [s] of the dynamic model (sub-stepping).
    memory_dx : float
        Cell size [m] of the rut memory along the travelled distance.
    spin_moment : str
        ``"axle"``: My about the wheel centre (docs/design.md §2; for the deformable
        tire the substitute circle's centre lies R - (r - delta) above it), or
        ``"seed"``: eq. (4.15) as written, the moment about the substitute
        circle's centre.  Identical for the rigid tire.
    memory_cells : int
        Number of rut-memory nodes (a ring buffer of ``memory_cells * memory_dx`` metres);
        0 switches the soil memory off (every contact meets virgin soil).
    relaxation_length : float
        Longitudinal relaxation length sigma_x [m] of the transient slip of the
        dynamic model (an extension beyond the seed, docs/model.md "Transient
        slip"); 0 (default) switches it off: the slip is eq. (4.22) of the
        instantaneous velocities.  0.25 m is the brush-model value for the
        seed's tire and soil.  Steady states, sweeps and ``contact_at`` never use it.
    relaxation_length_lateral : float
        Lateral relaxation length sigma_y [m] of the slip angle (eq. 4.25); 0 off,
        0.35 m the brush-model value.
    """

    mode: str = "deformable"
    soil_damping: bool = True
    n_quad: int = 8
    braking: str = "seed"
    v_eps: float = 0.02
    h_max: float = 1e-3
    memory_dx: float = 0.005
    memory_cells: int = 8192
    spin_moment: str = "axle"
    relaxation_length: float = 0.0
    relaxation_length_lateral: float = 0.0

    def __post_init__(self):
        if self.mode not in ("rigid", "deformable", "auto"):
            raise KimaValueError("mode", f"must be 'rigid', 'deformable' or 'auto', got {self.mode!r}")
        if self.spin_moment not in ("axle", "seed"):
            raise KimaValueError("spin_moment", f"must be 'axle' or 'seed', got {self.spin_moment!r}")
        if self.braking not in ("seed", "exact"):
            raise KimaValueError("braking", f"must be 'seed' or 'exact', got {self.braking!r}")
        if not 2 <= int(self.n_quad) <= 64:
            raise KimaValueError("n_quad", f"must be in [2, 64], got {self.n_quad}")
        for n in ("v_eps", "h_max", "memory_dx"):
            _positive(n, check_finite(n, getattr(self, n)))
        for n in ("relaxation_length", "relaxation_length_lateral"):
            if isinstance(getattr(self, n), bool):
                raise KimaValueError(n, f"must be a length in m, got {getattr(self, n)!r}")
            object.__setattr__(self, n, check_finite(n, getattr(self, n)))
            _nonneg(n, getattr(self, n))
        if int(self.memory_cells) != 0 and int(self.memory_cells) < 16:
            raise KimaValueError("memory_cells", f"must be 0 (no rut memory) or >= 16, got {self.memory_cells}")
        if int(self.memory_cells) > 10_000_000:
            raise KimaValueError("memory_cells", f"must be <= 1e7 (80 MB of rut memory), got {self.memory_cells}")
        _check_ranges(self, CONFIG_RANGES)

    def replace(self, **changes):
        """Return a copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)
