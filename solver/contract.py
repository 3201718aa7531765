"""The contracts that cross the package's seams, defined once.

Everything a stage hands to another stage by position or by code lives here:
the contact output vector (names, order, units, descriptions), the flag bits,
the model-mode codes, the tire inputs and the FMU's variable and parameter
tables.  The kernels, the FMU builder and slave, the co-simulation backends,
the gap base models, the MF runner and the tests derive from these tables; no
other module lays them out again.  The meaning of each entry is stated in
docs/design.md.

This module is plain Python (no numpy, no numba), so the FMU slave and any
importer can read it cheaply.

>>> OUTPUT_NAMES[:3], NO, OUTPUT_NAMES[O_FLAG], OUTPUT_NAMES[O_E0]
(('Fx', 'Fy', 'Fz'), 26, 'flags', 'E_compaction')
>>> Flag.SOIL_CLAMP | Flag.NOT_CONVERGED
<Flag.SOIL_CLAMP|NOT_CONVERGED: 9>
>>> Flag(9).names()
('SOIL_CLAMP', 'NOT_CONVERGED')
>>> Mode.from_name("mf"), Mode.AUTO.value
(<Mode.MF: 2>, 3)
"""

from collections import namedtuple
from enum import IntEnum, IntFlag

__all__ = [
    "Flag", "Mode", "Output", "OUTPUTS", "OUTPUT_NAMES", "NO", "CHANNELS", "WRENCH",
    "CLAMPED", "TABLE_CLAMP", "FLAG_DESCRIPTIONS", "INPUTS", "INPUT_NAMES", "FMU_OUTPUTS", "FMU_FLAGS", "TIRE_PARAMETERS", "SOIL_PARAMETERS",
    "FMU_PARAMETERS", "fmu_units", "fmu_variables", "column", "output_index",
    "O_FX", "O_FY", "O_FZ", "O_MY", "O_MZ", "O_RC", "O_SINK", "O_DEFL", "O_SLIP", "O_ALPHA",
    "O_LCON", "O_TH1", "O_TH2", "O_RSUB", "O_RUT", "O_FLAG",
    "ENERGIES", "ENERGY_NAMES", "MECHANISMS", "NE", "O_E0",
]


class Flag(IntFlag):
    """Bits of the ``flags`` output (docs/design.md "Flags").

    Combined with ``|``; a set of conditions is their OR, never a sum (inside
    the numba kernels the same bits are integers combined with ``|``).
    """

    #: KIMA: soil sinkage reached the substitute radius (theta1 = 90 deg), values clamped.
    #: MF table: load or inflation pressure outside the table, coefficients held at its edge.
    SOIL_CLAMP = 1
    #: carcass deflection reached the rim (r - rim_radius), clamped
    DEFL_CLAMP = 2
    #: the wheel is above the soil (all forces 0)
    NO_CONTACT = 4
    #: a root finder hit its iteration limit (the values are its last iterate)
    NOT_CONVERGED = 8

    def names(self):
        """Names of the bits set, lowest bit first (a tuple of str)."""
        return tuple(f.name for f in Flag if f & self)

    @property
    def clamped(self):
        """True if the result was clamped (soil or rim limit)."""
        return bool(self & CLAMPED)


#: the bits that mean "a value was clamped at a model limit"
CLAMPED = Flag.SOIL_CLAMP | Flag.DEFL_CLAMP
#: alias of bit 1 in the MF-table contact: load or pressure outside the table
TABLE_CLAMP = Flag.SOIL_CLAMP

#: one-line meaning of each bit (FMU variable description, reports)
FLAG_DESCRIPTIONS = {
    Flag.SOIL_CLAMP: "soil sinkage clamped (theta1 = 90 deg; MF: load/pressure outside the table)",
    Flag.DEFL_CLAMP: "deflection clamped at the rim",
    Flag.NO_CONTACT: "no contact (wheel above the soil)",
    Flag.NOT_CONVERGED: "root finder did not converge",
}


class Mode(IntEnum):
    """Model modes: one code per mode, the same in the kernels, the FMU and the masters.

    ``RIGID``, ``DEFORMABLE`` and ``MF`` are the FMU's ``mode`` parameter values;
    ``AUTO`` (Wong's critical pressure picks rigid or deformable per load,
    eq. 2.38) exists for steady states and sweeps only.
    """

    RIGID = 0
    DEFORMABLE = 1
    MF = 2
    AUTO = 3

    @classmethod
    def from_name(cls, name):
        """The mode of a lower-case name (``"rigid"``, ``"deformable"``, ``"mf"``, ``"auto"``)."""
        try:
            return cls[str(name).upper()]
        except KeyError:
            raise ValueError(f"unknown mode {name!r}; one of {[m.name.lower() for m in cls]}") from None

    @property
    def label(self):
        """Lower-case name, as used in configurations and scenario files."""
        return self.name.lower()


#: one output of the contact: ``name`` (kernel / Python), ``unit`` (SI), ``description``,
#: ``fmu`` (FMU variable name), ``tag`` (unit tag of CSV column names, ``Fx_N``)
Output = namedtuple("Output", "name unit description fmu tag")

#: The energy accumulators of the dynamic step, after the flags in the output vector: the work [J]
#: the wheel motion did on the tire-soil contact since the last reset, by mechanism
#: (docs/model.md "Energy by mechanism"; 0 in steady states, ``contact_at`` and MF mode).  The
#: first nine (:data:`MECHANISMS`) sum to the tire's wrench work -int (Fx vx + Fy vy + Fz vz + My omega) dt;
#: ``E_traction`` is not part of that sum.
ENERGIES = (
    Output("E_compaction", "J", "plastic work of the static normal stress on the virgin branch "
           "(eqs. 4.1, 4.2; its elastic share excluded) [J]", "E_compaction", "J"),
    Output("E_soil_elastic", "J", "work of the static normal stress stored elastically: on the "
           "unloading/reloading line (eq. 2.14) and the share (d sigma/dz)/k_u of virgin loading [J]",
           "E_soil_elastic", "J"),
    Output("E_soil_damping", "J", "work of the soil damping stress c_s (eq. 4.3) [J]", "E_soil_damping", "J"),
    Output("E_reload_damping", "J", "work of the reload damping c_h on the eq. (2.14) line [J]",
           "E_reload_damping", "J"),
    Output("E_shear_slip", "J", "work of the shear stress on the slip velocity of the wheel surface "
           "over the soil [J]", "E_shear_slip", "J"),
    Output("E_carcass_damping", "J", "work of the carcass damping D_t (eq. 4.17) [J]", "E_carcass_damping", "J"),
    Output("E_carcass_spring", "J", "work into the carcass spring K_t (eq. 4.17; stored) [J]",
           "E_carcass_spring", "J"),
    Output("E_carcass_rolling", "J", "rest of the spin work: the spin moment's levers about the wheel "
           "centre against the shear law's tread speed omega r (the deformable carcass's rolling work; "
           "0 for the rigid tire) [J]", "E_carcass_rolling", "J"),
    Output("E_reload_loop", "J", "work of the static normal stress dissipated on the two-slope reload "
           "loop's secant (reload_ratio < 1; its elastic share (d sigma/dz)/k_u excluded) [J]",
           "E_reload_loop", "J"),
    Output("E_traction", "J", "work of the shear stress's forward force on the wheel's travel "
           "(thrust; not part of the sum of the others) [J]", "E_traction", "J"),
)

#: The contact output vector, in kernel order (``out[O_*]``).
OUTPUTS = (
    Output("Fx", "N", "soil force on the wheel, forward [N]", "Fx", "N"),
    Output("Fy", "N", "soil force on the wheel, left [N]", "Fy", "N"),
    Output("Fz", "N", "soil force on the wheel, up [N] (> 0 soil pushes up)", "Fz", "N"),
    Output("My", "N.m", "soil moment about the spin axis [N m] (< 0 resists a driven wheel)", "My", "Nm"),
    Output("Mz", "N.m", "soil moment about the vertical axis [N m]", "Mz", "Nm"),
    Output("Rc", "N", "compaction resistance [N] (eq. 4.16 with R)", "Rc", "N"),
    Output("sinkage", "m", "soil sinkage of the contact's lowest point [m]", "sinkage", "m"),
    Output("deflection", "m", "carcass deflection [m]", "deflection", "m"),
    Output("slip", "1", "longitudinal slip [-] (eq. 4.22), > 0 driving", "slip", ""),
    Output("slip_angle", "rad", "slip angle [rad] (eq. 4.25)", "slip_angle", "rad"),
    Output("contact_length", "m", "contact length R (sin theta1 - sin theta2) [m]", "contact_length", "m"),
    Output("theta1", "rad", "entry angle [rad]", "theta1", "rad"),
    Output("theta2", "rad", "exit angle [rad] (<= 0)", "theta2", "rad"),
    Output("R", "m", "substitute-circle radius R [m] (eq. 4.18) [kernel output R]", "substitute_radius", "m"),
    Output("rut_depth", "m", "plastic rut depth left behind [m]", "rut_depth", "m"),
    Output("flags", "1", "bit set: " + ", ".join(f"{int(f)} {d}" for f, d in FLAG_DESCRIPTIONS.items()),
           "flags", ""),
) + ENERGIES
OUTPUT_NAMES = tuple(o.name for o in OUTPUTS)
NO = len(OUTPUTS)
(O_FX, O_FY, O_FZ, O_MY, O_MZ, O_RC, O_SINK, O_DEFL, O_SLIP, O_ALPHA, O_LCON,
 O_TH1, O_TH2, O_RSUB, O_RUT, O_FLAG) = range(16)
#: index of the first energy accumulator; they follow in :data:`ENERGIES` order
O_E0 = O_FLAG + 1
NE = len(ENERGIES)
ENERGY_NAMES = tuple(o.name for o in ENERGIES)
#: the accumulators that sum to the tire's wrench work (all but ``E_traction``)
MECHANISMS = ENERGY_NAMES[:-1]
assert OUTPUT_NAMES[O_FLAG] == "flags" and OUTPUT_NAMES[O_RSUB] == "R"
assert OUTPUT_NAMES[O_E0:] == ENERGY_NAMES and NO == O_E0 + NE

#: the wrench a master couples to its mechanics, leading every output vector
WRENCH = ("Fx", "Fy", "Fz", "My", "Mz")
#: what every co-simulation backend returns and a master records, in kernel order
#: (the contact geometry theta1, theta2, R and the flags stay inside the tire)
CHANNELS = tuple(n for n in OUTPUT_NAMES if n not in ("theta1", "theta2", "R", "flags"))
assert CHANNELS[:len(WRENCH)] == WRENCH

#: Real outputs of the FMU (everything but the flags, which is an Integer output), kernel order
FMU_OUTPUTS = tuple(o for o in OUTPUTS if o.name != "flags")
#: the FMU's Integer output
FMU_FLAGS = OUTPUTS[O_FLAG]

#: tire inputs: ``name``, start value, unit, description (the ``u`` vector of the masters)
Input = namedtuple("Input", "name start unit description")
INPUTS = (
    Input("x", 0.0, "m", "distance travelled by the wheel centre over the soil [m] (rut memory)"),
    Input("z", 1.0, "m", "wheel-centre height above the undisturbed soil surface [m]; contact when z < r"),
    Input("vx", 0.0, "m/s", "wheel-centre velocity, forward, wheel frame [m/s]"),
    Input("vy", 0.0, "m/s", "wheel-centre velocity, left, wheel frame [m/s]"),
    Input("vz", 0.0, "m/s", "wheel-centre velocity, up [m/s]"),
    Input("omega", 0.0, "rad/s", "spin rate [rad/s], > 0 rolling forward"),
)
INPUT_NAMES = tuple(i.name for i in INPUTS)

#: FMU parameters passed to :class:`solver.Tire` (same names)
TIRE_PARAMETERS = ("r", "b", "Kt", "Dt", "rim_radius", "inflation_pressure")
#: FMU parameters passed to :class:`solver.Soil` (same names)
SOIL_PARAMETERS = ("kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs", "kr", "c1", "c2", "ku", "reload_damping",
                   "reload_ratio")

#: one FMU parameter: ``name``, ``type`` (Real, Integer, Boolean, String), ``unit`` ("" none), ``description``
Parameter = namedtuple("Parameter", "name type unit description")
#: the FMU's parameters in value-reference order (after the inputs and outputs)
FMU_PARAMETERS = (
    Parameter("mode", "Integer", "", "0 rigid KIMA, 1 deformable KIMA, 2 MF table"),
    Parameter("soil_damping", "Boolean", "", "soil damping sigma_d on/off"),
    Parameter("exact_braking", "Boolean", "", "braking kinematics v/w = R/(1+i) instead of the seed's eq. (4.7)"),
    Parameter("seed_spin_moment", "Boolean", "", "My about the substitute circle's centre (eq. 4.15 as "
              "written) instead of the wheel centre"),
    Parameter("r", "Real", "m", "unloaded tire radius [m]"),
    Parameter("b", "Real", "m", "tire width [m]"),
    Parameter("Kt", "Real", "N/m", "carcass vertical stiffness [N/m] (eq. 4.17)"),
    Parameter("Dt", "Real", "N.s/m", "carcass vertical damping [N s/m] (eq. 4.17)"),
    Parameter("rim_radius", "Real", "m", "rim flange radius [m]; deflection limit r - rim_radius"),
    Parameter("kc", "Real", "", "Bekker cohesive modulus [Pa/m^(n-1)]"),
    Parameter("kphi", "Real", "", "Bekker frictional modulus [Pa/m^n]"),
    Parameter("n", "Real", "", "sinkage exponent [-]"),
    Parameter("c", "Real", "Pa", "cohesion [Pa]"),
    Parameter("phi", "Real", "rad", "internal friction angle [rad]"),
    Parameter("Kx", "Real", "m", "longitudinal shear deformation modulus [m]"),
    Parameter("Ky", "Real", "m", "lateral shear deformation modulus [m]"),
    Parameter("cs", "Real", "N.s/m", "soil damping coefficient [N s/m] (eq. 4.3)"),
    Parameter("kr", "Real", "", "exit sinkage ratio [-]"),
    Parameter("c1", "Real", "", "theta_m = theta1 (c1 + c2 i): c1 [-]"),
    Parameter("c2", "Real", "", "theta_m = theta1 (c1 + c2 i): c2 [-]"),
    Parameter("ku", "Real", "Pa/m", "unloading/reloading modulus [Pa/m] (eq. 2.14)"),
    Parameter("inflation_pressure", "Real", "Pa", "inflation pressure [Pa] (MF table look-up; Kt, Dt with "
              "tire_pressure_law)"),
    Parameter("relaxation_length", "Real", "m", "longitudinal relaxation length sigma_x [m] of the "
              "transient slip (not in the seed); 0 = off: instantaneous slip, eq. (4.22)"),
    Parameter("relaxation_length_lateral", "Real", "m", "lateral relaxation length sigma_y [m] of the "
              "slip angle (not in the seed); 0 = off: eq. (4.25)"),
    Parameter("mf_table", "String", "", "MF table: file in resources/solver data, or an absolute path"),
    Parameter("cache_dir", "String", "", "cache folder for the code copy and numba cache; "
              "empty: $KIMATIRE_CACHE_DIR or the per-user cache"),
    Parameter("rut_group", "String", "", "instances of this FMU in one process with the same non-empty "
              "rut_group share one rut memory (x in one frame along the track, e.g. a rear wheel in the "
              "front wheel's rut); joining at initialisation clears it; empty: own memory. Modes 0 and 1"),
    Parameter("reload_damping", "Real", "s/m", "soil damping factor c_h [s/m] on the unloading/reloading "
              "line of eq. (2.14), sigma (1 + c_h v_n) (not in the seed); 0 = the seed's elastic line"),
    Parameter("reload_ratio", "Real", "", "reload stiffness ratio rho [-] in (0, 1] of the two-slope reload "
              "loop (not in the seed): unloading on eq. (2.14)'s k_u, reloading on a secant of modulus "
              "down to rho k_u; 1 = the seed's line"),
    Parameter("tire_pressure_law", "Boolean", "", "Kt, Dt are the 700 kPa values; scale them to "
              "inflation_pressure by the tire preset's law (Tire.at_pressure, seed Table 5.10, 500/700 kPa)"),
    Parameter("soil_file", "String", "", "soil property file ([soil] TOML, e.g. written by kima fe calibrate); "
              "non-empty: its soil replaces kc ... reload_ratio, which must keep their start values; "
              "absolute path, or relative: FMU resources, then solver data, then the working directory"),
)
assert set(TIRE_PARAMETERS + SOIL_PARAMETERS) <= {p.name for p in FMU_PARAMETERS}


def output_index(names):
    """Kernel indices (list of int) of the outputs ``names``.

    >>> output_index(("Fz", "flags"))
    [2, 15]
    """
    return [OUTPUT_NAMES.index(n) for n in names]


def column(name):
    """CSV column name of an output with its unit tag (``"Fx_N"``, ``"Mz_Nm"``, ``"slip"``).

    >>> column("Mz"), column("R"), column("slip")
    ('Mz_Nm', 'R_m', 'slip')
    """
    o = OUTPUTS[OUTPUT_NAMES.index(name)]
    return f"{o.name}_{o.tag}" if o.tag else o.name


def fmu_units():
    """SI unit of each Real FMU variable that has one (name -> unit string of modelDescription.xml)."""
    units = {i.name: i.unit for i in INPUTS}
    units.update({o.fmu: o.unit for o in FMU_OUTPUTS if o.unit != "1"})
    units.update({p.name: p.unit for p in FMU_PARAMETERS if p.type == "Real" and p.unit})
    return units


def fmu_variables():
    """The FMU's variable table as plain data (JSON-ready), in value-reference order.

    Returns
    -------
    dict
        ``inputs``: [name, start, description]; ``outputs``: [fmu name, description]
        (Real, kernel order); ``flags``: description of the Integer output;
        ``parameters``: [name, type, description].  The FMU slave declares its
        variables from this table (it is written into the FMU's build manifest).
    """
    return {
        "inputs": [[i.name, i.start, i.description] for i in INPUTS],
        "outputs": [[o.fmu, o.description] for o in FMU_OUTPUTS],
        "flags": FMU_FLAGS.description,
        "parameters": [[p.name, p.type, p.description] for p in FMU_PARAMETERS],
    }
