"""Frontal bulldozing (bow-wave) resistance of a wheel pushing soil ahead of itself.

The analytical model of the seed leaves it out on purpose ("Since the soil deformation is rather
limited compared to the tire diameter, the bulldozing effect is not considered in the model",
ch. 4.1; its conclusions list "the bulldozing resistance" among the effects the analytical models
ignore, ch. 8).  The seed names the quantity (nomenclature: R_b, bulldozing resistance) and uses it
only sideways, in the lateral force of a rigid wheel (eq. 2.34) and in its Magic-Formula term
(eq. 5.20); the frontal form is not in the seed.  It is taken here from Bekker's bulldozing
resistance as given by Wong (J. Y. Wong, *Theory of Ground Vehicles*, Wiley, the terramechanics chapter,
"Bulldozing resistance"; M. G. Bekker, *Theory of Land Locomotion*, 1956): the passive earth
pressure on the front of a wheel of width b sunk to the depth z

    R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma)                       (Wong, Bekker)
    K_pc = (N_c - tan phi) cos^2 phi,   K_pgamma = (2 N_gamma / tan phi + 1) cos^2 phi

with N_c, N_gamma Terzaghi's bearing capacity factors (:func:`bearing_factors`).

Only plain numpy: the term is evaluated a few times per diagnosis or table (no hot path).
"""

import math

import numpy as np

from ..errors import KimaValueError

__all__ = ["BEARING_FORMS", "bearing_factors", "passive_coefficients", "frontal_bulldozing_resistance"]

#: Closed forms of the bearing capacity factors :func:`bearing_factors` knows.
BEARING_FORMS = ("terzaghi", "vesic")


def _check_phi(phi):
    phi = np.asarray(phi, dtype=float)
    if not np.all(np.isfinite(phi)):
        raise KimaValueError("phi", "must be finite (not NaN or inf)")
    if np.any(phi <= 0.0) or np.any(phi >= 0.5 * math.pi):
        raise KimaValueError("phi", f"must be in (0, pi/2) rad (the closed forms divide by tan phi); got "
                                    f"{float(np.min(phi))!r}..{float(np.max(phi))!r}")
    return phi


def bearing_factors(phi, form="terzaghi"):
    """Bearing capacity factors (N_c, N_q, N_gamma) [-] of a friction angle.

    Parameters
    ----------
    phi : array_like
        Angle of internal friction [rad], in (0, pi/2).
    form : {"terzaghi", "vesic"}
        ``"terzaghi"``: Terzaghi's (1943) general shear factors, the ones Wong's bulldozing
        resistance names: N_q = exp(2 (3 pi/4 - phi/2) tan phi) / (2 cos^2(pi/4 + phi/2)),
        N_c = (N_q - 1) cot phi (both closed forms of Terzaghi's mechanism), and N_gamma by
        Coduto's closed-form fit to Terzaghi's chart, N_gamma = 2 (N_q + 1) tan phi / (1 + 0.4 sin 4 phi)
        (D. P. Coduto, *Foundation Design*, 2nd ed., 2001).  ``"vesic"``: Prandtl-Reissner
        N_q = exp(pi tan phi) tan^2(pi/4 + phi/2), N_c = (N_q - 1) cot phi, Vesic's (1973)
        N_gamma = 2 (N_q + 1) tan phi (the factors of the sidewall form of ``lateral_bulldozing``).

    Returns
    -------
    tuple of ndarray
        ``(N_c, N_q, N_gamma)`` [-].

    Raises
    ------
    KimaValueError
        ``phi`` not finite or outside (0, pi/2); ``form`` unknown.

    >>> nc, nq, ng = bearing_factors(math.radians(30.0))      # Terzaghi's tables: 37.16, 22.46
    >>> round(float(nc), 2), round(float(nq), 2)
    (37.16, 22.46)
    >>> nc, nq, ng = bearing_factors(math.radians(30.0), "vesic")   # Vesic's table: 30.14, 18.40, 22.40
    >>> round(float(nc), 2), round(float(nq), 2), round(float(ng), 2)
    (30.14, 18.4, 22.4)
    """
    phi = _check_phi(phi)
    tp = np.tan(phi)
    if form == "terzaghi":
        nq = np.exp(2.0 * (0.75 * math.pi - 0.5 * phi) * tp) / (2.0 * np.cos(0.25 * math.pi + 0.5 * phi) ** 2)
        ng = 2.0 * (nq + 1.0) * tp / (1.0 + 0.4 * np.sin(4.0 * phi))
    elif form == "vesic":
        nq = np.exp(math.pi * tp) * np.tan(math.pi / 4 + phi / 2) ** 2
        ng = 2.0 * (nq + 1.0) * tp
    else:
        raise KimaValueError("form", f"unknown bearing-factor form {form!r}; one of {BEARING_FORMS}")
    nc = (nq - 1.0) / tp
    return nc, nq, ng


def passive_coefficients(phi, form="terzaghi"):
    """Wong's passive coefficients (K_pc, K_pgamma) [-] of the bulldozing resistance.

    K_pc = (N_c - tan phi) cos^2 phi and K_pgamma = (2 N_gamma / tan phi + 1) cos^2 phi (Wong,
    *Theory of Ground Vehicles*, "Bulldozing resistance"), with N_c, N_gamma of
    :func:`bearing_factors` (``form``).

    Parameters
    ----------
    phi : array_like
        Angle of internal friction [rad], in (0, pi/2).
    form : {"terzaghi", "vesic"}
        Bearing factors (:func:`bearing_factors`).

    Returns
    -------
    tuple of ndarray
        ``(K_pc, K_pgamma)`` [-].

    >>> kpc, kpg = passive_coefficients(math.radians(30.0))
    >>> round(float(kpc), 2)                                  # (37.16 - tan 30 deg) * 0.75
    27.44
    """
    phi = _check_phi(phi)
    nc, _, ng = bearing_factors(phi, form)
    tp, c2 = np.tan(phi), np.cos(phi) ** 2
    return (nc - tp) * c2, (2.0 * ng / tp + 1.0) * c2


def _nonneg(name, x, positive=False):
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise KimaValueError(name, "must be finite (not NaN or inf)")
    if positive and np.any(x <= 0.0):
        raise KimaValueError(name, f"must be > 0; got {float(np.min(x))!r}")
    if np.any(x < 0.0):
        raise KimaValueError(name, f"must be >= 0; got {float(np.min(x))!r}")
    return x


def frontal_bulldozing_resistance(z, b, c, phi, gamma, form="terzaghi"):
    """Bulldozing resistance R_b [N] of a wheel sunk to ``z`` that pushes the soil ahead of it.

    Bekker's bulldozing resistance as given by Wong (*Theory of Ground Vehicles*, terramechanics chapter):

        R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma)

    the passive earth pressure of the soil wedge in front of the wheel over its sunken depth z
    (cohesion term uniform, weight term triangular), K_pc, K_pgamma of
    :func:`passive_coefficients`.  The seed's analytical model has no such term (ch. 4.1); its
    R_b (nomenclature) enters only the lateral force (eq. 2.34, eq. 5.20).

    Parameters
    ----------
    z : array_like
        Sinkage of the wheel's lowest point below the undisturbed surface [m], >= 0.
    b : array_like
        Tire (contact) width [m], > 0.
    c : array_like
        Soil cohesion [Pa], >= 0.
    phi : array_like
        Angle of internal friction [rad], in (0, pi/2).
    gamma : array_like
        Soil unit weight [N/m^3] (bulk density times g), >= 0.
    form : {"terzaghi", "vesic"}
        Bearing factors (:func:`bearing_factors`); Wong names Terzaghi's.

    Returns
    -------
    ndarray
        R_b [N] (>= 0), the force resisting the wheel's travel; the arguments broadcast.

    Raises
    ------
    KimaValueError
        A NaN/inf or negative input, b <= 0, phi outside (0, pi/2); the message names the field.

    >>> phi = math.radians(30.0)
    >>> kpc, kpg = passive_coefficients(phi)
    >>> r = frontal_bulldozing_resistance(0.03, 0.28, 1.0e4, phi, 1.7e4)
    >>> bool(abs(r - 0.28 * (0.67 * 1.0e4 * 0.03 * kpc + 0.5 * 0.03 ** 2 * 1.7e4 * kpg)) < 1e-9)
    True
    >>> float(frontal_bulldozing_resistance(0.0, 0.28, 1.0e4, phi, 1.7e4))
    0.0
    """
    z = _nonneg("z", z)
    b = _nonneg("b", b, positive=True)
    c = _nonneg("c", c)
    gamma = _nonneg("gamma", gamma)
    kpc, kpg = passive_coefficients(phi, form)
    return b * (0.67 * c * z * kpc + 0.5 * z * z * gamma * kpg)       # Wong / Bekker R_b
