"""Peer comparison of the soil kernel with KratosMultiphysics' Drucker-Prager laws (optional).

KratosMultiphysics (pip wheels ``KratosMultiphysics``, ``KratosStructuralMechanicsApplication``,
``KratosConstitutiveLawsApplication``; not a dependency of the package) has small- and
finite-strain isotropic plasticity laws with a Drucker-Prager yield surface and potential,
but no cap.  This module drives one Kratos constitutive law and this package's MDPC kernel
with the cap switched off (:meth:`~solver.fe.material.Material.with_cap`) along the same
homogeneous deformation paths of a block pressed by its top face -- laterally confined
(oedometric) and with the volume held (isochoric) -- and reports the stress differences.
How the parameters map and why the finite-strain results differ: ``docs/fe_materials.md``
("Peer comparison with Kratos").

Run: ``python -m solver.fe.peer_kratos --out DIR`` (prints the table, writes a PNG), or the
marked test ``python -m pytest -m peer tests/test_fe_material_peer.py``.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from . import material as mat

__all__ = ["kratos_available", "kratos_drucker_prager", "dp_parameters", "block_paths", "compare",
           "plot_comparison"]

#: Kratos constitutive-law class names.
KRATOS_LAWS = {"small": "SmallStrainIsotropicPlasticity3DDruckerPragerDruckerPrager",
               "finite": "FiniteStrainIsotropicPlasticity3DDruckerPragerDruckerPrager"}


def kratos_available():
    """True if the Kratos constitutive-laws application imports."""
    try:
        import KratosMultiphysics.ConstitutiveLawsApplication  # noqa: F401
    except ImportError:
        return False
    return True


def dp_parameters(soil):
    """Kratos Drucker-Prager parameters equivalent to the seed's shear surface (eq. 5.6, K = 1).

    Kratos' cone  2 sin(phi) I1 / (sqrt(3)(3 - sin(phi))) + sqrt(J2) = threshold, with the
    threshold from the uniaxial tensile yield stress sigma_t, is q = d + p tan(beta) with
    tan(beta) = 6 sin(phi) / (3 - sin(phi)) and d = sigma_t (3 + sin(phi)) / (3 - sin(phi)).

    Parameters
    ----------
    soil : FESoil

    Returns
    -------
    dict
        ``friction_angle_deg`` (Kratos phi) and ``yield_stress`` sigma_t [Pa].
    """
    tb = math.tan(soil.friction_angle)
    s = 3.0 * tb / (6.0 + tb)
    return {"friction_angle_deg": math.degrees(math.asin(s)), "yield_stress": soil.cohesion * (3.0 - s) / (3.0 + s)}


def kratos_drucker_prager(soil, F_path, law="finite"):
    """Cauchy stress of a Kratos Drucker-Prager law along a path of deformation gradients.

    Perfect plasticity (``HARDENING_CURVE`` 3), associated flow (dilatancy = friction angle).

    Parameters
    ----------
    soil : FESoil
        Elastic constants, cohesion and friction angle (mapped by :func:`dp_parameters`).
    F_path : ndarray (n, 3, 3)
        Deformation gradients [-].
    law : str
        ``"small"`` (strain = sym(F) - I) or ``"finite"`` (Kratos computes its strain from F).

    Returns
    -------
    ndarray (n, 6)
        Cauchy stress [Pa], ``[xx, yy, zz, xy, yz, zx]``, tension positive.
    """
    import KratosMultiphysics as KM
    import KratosMultiphysics.ConstitutiveLawsApplication as CLA
    import KratosMultiphysics.StructuralMechanicsApplication  # noqa: F401  (registers the variables)

    dp = dp_parameters(soil)
    model = KM.Model()
    mp = model.CreateModelPart("point")
    nodes = [mp.CreateNewNode(i + 1, *xyz) for i, xyz in enumerate([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)])]
    geom = KM.Tetrahedra3D4(*nodes)
    prop = KM.Properties(1)
    prop.SetValue(KM.YOUNG_MODULUS, soil.youngs_modulus)
    prop.SetValue(KM.POISSON_RATIO, soil.poisson)
    prop.SetValue(KM.YIELD_STRESS, dp["yield_stress"])
    prop.SetValue(CLA.FRICTION_ANGLE, dp["friction_angle_deg"])
    prop.SetValue(CLA.DILATANCY_ANGLE, dp["friction_angle_deg"])
    prop.SetValue(CLA.HARDENING_CURVE, 3)          # perfect plasticity
    prop.SetValue(CLA.SOFTENING_TYPE, 1)
    prop.SetValue(KM.FRACTURE_ENERGY, 1e12)        # no softening regularisation in play
    cl = getattr(CLA, KRATOS_LAWS[law])()
    info = KM.ProcessInfo()
    N = KM.Vector(4)
    for i in range(4):
        N[i] = 0.25
    cl.Check(prop, geom, info)
    cl.InitializeMaterial(prop, geom, N)
    opts = KM.Flags()
    opts.Set(KM.ConstitutiveLaw.USE_ELEMENT_PROVIDED_STRAIN, law == "small")
    opts.Set(KM.ConstitutiveLaw.COMPUTE_STRESS, True)
    opts.Set(KM.ConstitutiveLaw.COMPUTE_CONSTITUTIVE_TENSOR, True)
    par = KM.ConstitutiveLawParameters()
    par.SetOptions(opts)
    par.SetProcessInfo(info)
    par.SetMaterialProperties(prop)
    par.SetElementGeometry(geom)
    par.SetShapeFunctionsValues(N)
    # the parameters object keeps raw references: every Kratos array handed to it stays alive here
    DN = KM.Matrix(4, 3, 0.0)
    par.SetShapeFunctionsDerivatives(DN)
    stress = KM.Vector(6, 0.0)
    C = KM.Matrix(6, 6, 0.0)
    strain = KM.Vector(6)
    F = KM.Matrix(3, 3)
    out = np.empty((len(F_path), 6))
    order = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]      # Kratos 3D Voigt order, engineering shear
    for k, Fn in enumerate(np.asarray(F_path, float)):
        e = 0.5 * (Fn + Fn.T) - np.eye(3)
        for i, (a, b) in enumerate(order):
            strain[i] = e[a, b] * (1.0 if a == b else 2.0)
            stress[i] = 0.0
        for a in range(3):
            for b in range(3):
                F[a, b] = Fn[a, b]
        par.SetStrainVector(strain)
        par.SetStressVector(stress)
        par.SetConstitutiveMatrix(C)
        par.SetDeformationGradientF(F)
        par.SetDeterminantF(float(np.linalg.det(Fn)))
        cl.CalculateMaterialResponseCauchy(par)
        cl.FinalizeMaterialResponseCauchy(par)
        s = par.GetStressVector()
        out[k] = [s[i] for i in range(6)]
    return out


def block_paths(strain=0.2, n=400):
    """Homogeneous deformation of a block pressed by its top face (z) to ``strain`` [-].

    Returns
    -------
    dict
        name -> F_path (n, 3, 3): ``oedometric`` (sides held, J = lambda_z) and ``isochoric``
        (sides follow at lambda_z^(-1/2), J = 1).
    """
    lz = np.linspace(1.0, 1.0 - strain, n + 1)[1:]
    out = {}
    for name, expo in (("oedometric", 0.0), ("isochoric", -0.5)):
        lx = lz ** expo
        out[name] = np.array([np.diag([a, a, b]) for a, b in zip(lx, lz)])
    return out


def _ours(material, F_path, small):
    """This package's kernel along the same path: D dt of the coaxial stretch (log increments),
    or, with ``small``, the increments of sym(F) - I (the small-strain law's strain)."""
    if small:
        e = np.array([np.diag(0.5 * (F + F.T) - np.eye(3)) for F in F_path])
    else:
        e = np.log(np.array([np.diag(F) for F in F_path]))
    de = np.zeros((len(F_path), 6))
    de[:, :3] = np.diff(np.vstack([np.zeros(3), e]), axis=0)
    sig, _ = mat.run_strain_path(material, de, F_path=None if small else F_path)
    return sig


def compare(soil, strain=0.2, n=400, checkpoints=(0.01, 0.05, 0.2)):
    """Run both codes on the block paths; stresses and relative differences at checkpoints.

    Parameters
    ----------
    soil : FESoil
    strain : float
        Final top-face compression [-].
    n : int
        Increments.
    checkpoints : tuple of float
        Compressions at which to report [-].

    Returns
    -------
    dict
        ``rows`` (list of dicts: path, law, compression, J, sigma_zz of Kratos and ours [Pa],
        relative difference of the stress tensors, Kratos / ours), and the paths' arrays for plots.
    """
    m = soil.material().with_cap(False)
    rows, curves = [], {}
    for name, Fp in block_paths(strain, n).items():
        lz = Fp[:, 2, 2]
        for law in ("small", "finite"):
            sk = kratos_drucker_prager(soil, Fp, law)
            so = _ours(m, Fp, small=(law == "small"))
            curves[(name, law)] = (1.0 - lz, sk, so)
            for c in checkpoints:
                k = int(np.argmin(np.abs((1.0 - lz) - c)))
                rel = np.max(np.abs(sk[k] - so[k])) / np.max(np.abs(so[k]))
                rows.append(dict(path=name, law=law, compression=float(1.0 - lz[k]), J=float(np.linalg.det(Fp[k])),
                                 kratos_szz=float(sk[k, 2]), ours_szz=float(so[k, 2]), rel_diff=float(rel),
                                 ratio=float(sk[k, 2] / so[k, 2])))
    return {"rows": rows, "curves": curves}


def plot_comparison(result, path, title=""):
    """PNG of sigma_zz vs compression for both codes, both paths, both Kratos laws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, name in zip(axes, ("oedometric", "isochoric")):
        for law, col in (("small", "C0"), ("finite", "C3")):
            c, sk, so = result["curves"][(name, law)]
            ax.plot(c * 100, -sk[:, 2] / 1e6, color=col, lw=2.5, alpha=0.5, label=f"Kratos {law}-strain DP")
            ax.plot(c * 100, -so[:, 2] / 1e6, color=col, ls="--", lw=1.2,
                    label="KIMA kernel, cap off" + (" (small strain)" if law == "small" else " (log increments)"))
        ax.set_xlabel("top-face compression [%]")
        ax.set_ylabel(r"$-\sigma_{zz}$ [MPa]")
        ax.set_title(f"{name} block" + (f" - {title}" if title else ""))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    """``python -m solver.fe.peer_kratos [--soil FILE] [--out DIR]``."""
    from .soilfile import FESoil, load_fe_soil

    ap = argparse.ArgumentParser(prog="python -m solver.fe.peer_kratos", description=__doc__.split("\n")[0])
    ap.add_argument("--soil", default=None, help="FE soil file (default: the chapter-5 soil)")
    ap.add_argument("--out", default=".", help="folder for the PNG")
    ap.add_argument("--strain", type=float, default=0.2, help="final compression [-]")
    a = ap.parse_args(argv)
    if not kratos_available():
        print("KratosMultiphysics is not installed (pip install KratosMultiphysics "
              "KratosStructuralMechanicsApplication KratosConstitutiveLawsApplication)", file=sys.stderr)
        return 2
    soil = load_fe_soil(a.soil) if a.soil else FESoil.chapter5()
    res = compare(soil, strain=a.strain)
    print(f"{'path':<11}{'law':<8}{'compr.':>8}{'J':>8}{'Kratos s_zz [kPa]':>19}{'ours [kPa]':>12}"
          f"{'max rel diff':>14}{'ratio':>8}")
    for r in res["rows"]:
        print(f"{r['path']:<11}{r['law']:<8}{r['compression']:>8.3f}{r['J']:>8.3f}{r['kratos_szz'] / 1e3:>19.1f}"
              f"{r['ours_szz'] / 1e3:>12.1f}{r['rel_diff']:>14.2e}{r['ratio']:>8.4f}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    png = plot_comparison(res, out / "fe_peer_kratos.png", title=soil.name)
    print(f"wrote {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
