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

The same block is also meshed and run by both explicit engines (:func:`compare_block`: Kratos'
structural explicit solver and this project's :func:`solver.fe.run`).

Run: ``python -m solver.fe.peer_kratos --out DIR`` (prints the table, writes PNGs), or the
marked test ``python -m pytest -m peer tests/test_fe_material_peer.py``.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from . import material as mat

__all__ = ["kratos_available", "kratos_drucker_prager", "dp_parameters", "block_paths", "compare",
           "plot_comparison", "kratos_block", "engine_block", "compare_block", "plot_block"]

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


def _top_displacement(t, compression, size, t_end):
    """Smooth ramp of the top face [m]: -c L (t/T - sin(pi t/T)/pi), zero velocity at both ends."""
    return -compression * size * (t / t_end - math.sin(math.pi * t / t_end) / math.pi)


def kratos_block(soil, compression=0.02, size=0.1, n=2, t_end=0.05, dt=1e-4, workdir=None):
    """Kratos' explicit structural solver on a block pressed by its top face (cap-free DP law).

    A cube of ``size`` [m] with n^3 ``TotalLagrangianElement3D8N`` elements and Kratos'
    ``FiniteStrainIsotropicPlasticity3DDruckerPragerDruckerPrager`` (perfect plasticity, associated),
    bottom held in z, the four sides held normally (rollers), the top face moved down by
    ``compression * size`` along a smooth ramp in ``t_end`` [s] by Kratos' central-difference
    scheme.  (That scheme keeps a fixed dof at its previous value, so the ramp is imposed through
    the previous-step buffer of the top nodes.)

    Returns
    -------
    dict
        ``time_s``, ``top_u_z_m`` and the element-mean Cauchy stress ``sig`` (k, 6) [Pa] per step.
    """
    import json
    import os
    import tempfile

    import KratosMultiphysics as KM
    import KratosMultiphysics.ConstitutiveLawsApplication  # noqa: F401
    import KratosMultiphysics.StructuralMechanicsApplication  # noqa: F401
    from KratosMultiphysics.StructuralMechanicsApplication.structural_mechanics_analysis import \
        StructuralMechanicsAnalysis

    dp = dp_parameters(soil)
    xs = np.linspace(0.0, size, n + 1)
    nid = {}
    lines = ["Begin ModelPartData", "End ModelPartData", "Begin Properties 1", "End Properties", "Begin Nodes"]
    for k, z in enumerate(xs):
        for j, y in enumerate(xs):
            for i, x in enumerate(xs):
                nid[(i, j, k)] = len(nid) + 1
                lines.append(f"{nid[(i, j, k)]} {float(x)!r} {float(y)!r} {float(z)!r}")
    lines += ["End Nodes", "Begin Elements TotalLagrangianElement3D8N"]
    ne = 0
    for k in range(n):
        for j in range(n):
            for i in range(n):
                ne += 1
                c = [nid[q] for q in ((i, j, k), (i + 1, j, k), (i + 1, j + 1, k), (i, j + 1, k),
                                      (i, j, k + 1), (i + 1, j, k + 1), (i + 1, j + 1, k + 1), (i, j + 1, k + 1))]
                lines.append(f"{ne} 1 " + " ".join(map(str, c)))
    lines.append("End Elements")
    sets = {"block": lambda i, j, k: True, "bottom": lambda i, j, k: k == 0, "top": lambda i, j, k: k == n,
            "xmin": lambda i, j, k: i == 0, "xmax": lambda i, j, k: i == n,
            "ymin": lambda i, j, k: j == 0, "ymax": lambda i, j, k: j == n}
    for name, sel in sets.items():
        lines.append(f"Begin SubModelPart {name}")
        if name == "block":
            lines += ["Begin SubModelPartElements", *map(str, range(1, ne + 1)), "End SubModelPartElements"]
        lines += ["Begin SubModelPartNodes", *[str(v) for key, v in nid.items() if sel(*key)],
                  "End SubModelPartNodes", "End SubModelPart"]
    materials = {"properties": [{"model_part_name": "Structure.block", "properties_id": 1, "Material": {
        "constitutive_law": {"name": KRATOS_LAWS["finite"]},
        "Variables": {"DENSITY": soil.density, "YOUNG_MODULUS": soil.youngs_modulus, "POISSON_RATIO": soil.poisson,
                      "YIELD_STRESS": dp["yield_stress"], "FRICTION_ANGLE": dp["friction_angle_deg"],
                      "DILATANCY_ANGLE": dp["friction_angle_deg"], "HARDENING_CURVE": 3, "SOFTENING_TYPE": 1,
                      "FRACTURE_ENERGY": 1e12},
        "Tables": {}}}]}

    def hold(part, dof):
        c = [d == dof for d in "xyz"]
        return {"python_module": "assign_vector_variable_process", "kratos_module": "KratosMultiphysics",
                "Parameters": {"model_part_name": "Structure." + part, "variable_name": "DISPLACEMENT",
                               "constrained": c, "value": [0.0 if x else None for x in c], "interval": [0.0, "End"]}}

    params = {"problem_data": {"problem_name": "block", "parallel_type": "OpenMP", "echo_level": 0,
                               "start_time": 0.0, "end_time": t_end},
              "solver_settings": {"solver_type": "Dynamic", "model_part_name": "Structure", "domain_size": 3,
                                  "echo_level": 0, "analysis_type": "non_linear", "time_integration_method": "explicit",
                                  "scheme_type": "central_differences", "time_step_prediction_level": 0,
                                  "model_import_settings": {"input_type": "mdpa", "input_filename": "block"},
                                  "material_import_settings": {"materials_filename": "materials.json"},
                                  "time_stepping": {"time_step": dt}, "rotation_dofs": False,
                                  "compute_reactions": False},
              "processes": {"constraints_process_list": [hold("bottom", "z"), hold("top", "z"), hold("xmin", "x"),
                                                         hold("xmax", "x"), hold("ymin", "y"), hold("ymax", "y")],
                            "loads_process_list": [], "list_other_processes": []},
              "output_processes": {}}

    class _Block(StructuralMechanicsAnalysis):
        def InitializeSolutionStep(self):
            super().InitializeSolutionStep()
            mp = self.model["Structure"]
            u = _top_displacement(mp.ProcessInfo[KM.TIME], compression, size, t_end)
            for nd in mp.GetSubModelPart("top").Nodes:
                nd.SetSolutionStepValue(KM.DISPLACEMENT_Z, 1, u)
                nd.SetSolutionStepValue(KM.DISPLACEMENT_Z, 0, u)

        def FinalizeSolutionStep(self):
            super().FinalizeSolutionStep()
            mp = self.model["Structure"]
            sig = [[list(v) for v in el.CalculateOnIntegrationPoints(KM.CAUCHY_STRESS_VECTOR, mp.ProcessInfo)]
                   for el in mp.Elements]
            uz = np.mean([nd.GetSolutionStepValue(KM.DISPLACEMENT_Z) for nd in mp.GetSubModelPart("top").Nodes])
            self.rec.append((mp.ProcessInfo[KM.TIME], uz, *np.mean(sig, axis=(0, 1))))

    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        Path(tmp, "block.mdpa").write_text("\n".join(lines) + "\n")
        Path(tmp, "materials.json").write_text(json.dumps(materials))
        os.chdir(tmp)
        try:
            sim = _Block(KM.Model(), KM.Parameters(json.dumps(params)))
            sim.rec = []
            sim.Run()
        finally:
            os.chdir(cwd)
    r = np.array(sim.rec)
    # Kratos' 3D Voigt order [xx, yy, zz, xy, yz, xz] is the package's order
    return {"time_s": r[:, 0], "top_u_z_m": r[:, 1], "sig": r[:, 2:8]}


def engine_block(soil, compression=0.02, size=0.1, n=2, t_end=0.05):
    """This project's explicit engine on the same block, MDPC with the cap switched off.

    Returns
    -------
    dict
        ``time_s``, ``top_u_z_m`` (from the imposed ramp), ``top_RF_z_N`` history, the final
        element stresses ``sig_final`` (ne, 6) [Pa], and the ``energies`` of the run.
    """
    from .explicit import ExplicitSettings, FEModel, run
    from .mesh import box_mesh

    xs = np.linspace(0.0, size, n + 1)
    model = FEModel(box_mesh(xs, xs, xs), [soil.material().with_cap(False)])
    for part, dof in (("zmin", "z"), ("xmin", "x"), ("xmax", "x"), ("ymin", "y"), ("ymax", "y")):
        model.fix(part, dof)
    v = lambda t: -compression * size / t_end * (1.0 - math.cos(math.pi * t / t_end))   # d/dt of the ramp
    model.prescribe_velocity("zmax", "z", v, name="top")
    res = run(model, ExplicitSettings(t_end=t_end, output_dir=None, progress=False, png=False,
                                      history_interval=t_end / 100))
    t = res.history["time_s"]
    return {"time_s": t, "top_u_z_m": np.array([_top_displacement(x, compression, size, t_end) for x in t]),
            "top_RF_z_N": res.history["top_RF_z_N"], "sig_final": res.sig, "energies": res.energies,
            "area_m2": size * size}


def compare_block(soil, compression=0.02, size=0.1, n=2, t_end=0.05):
    """Both engines on the pressed block; top-face stress vs compression and the final difference.

    Returns
    -------
    dict
        ``kratos`` and ``engine`` results, ``c_*`` compression and ``szz_*`` [Pa] arrays of both (the
        engine's from the top reaction force / the area), ``szz_kratos_at_end`` (Kratos interpolated to
        the final compression), ``ratio`` = that / the engine's element-mean sigma_zz, and ``J``.
    """
    k = kratos_block(soil, compression, size, n, t_end)
    e = engine_block(soil, compression, size, n, t_end)
    ck = -k["top_u_z_m"] / size
    ce = -e["top_u_z_m"] / size
    s_e = e["top_RF_z_N"] / e["area_m2"]          # the reaction on the top face / A (area unchanged: sides held)
    return {"kratos": k, "engine": e, "c_kratos": ck, "szz_kratos": k["sig"][:, 2], "c_engine": ce,
            "szz_engine": -np.abs(s_e), "J": 1.0 - compression,
            # at the same compression (Kratos' time loop may end one step past t_end)
            "szz_kratos_at_end": float(np.interp(compression, ck, k["sig"][:, 2])),
            "ratio": float(np.interp(compression, ck, k["sig"][:, 2]) / e["sig_final"][:, 2].mean())}


def plot_block(res, path, title=""):
    """PNG: top-face stress vs compression, Kratos explicit vs this engine (cap off)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ax.plot(res["c_kratos"] * 100, -res["szz_kratos"] / 1e3, "C3-", lw=2.5, alpha=0.5,
            label="Kratos explicit, finite-strain DP (Cauchy)")
    ax.plot(res["c_engine"] * 100, -res["szz_engine"] / 1e3, "C0--", lw=1.3, label="KIMA engine, MDPC cap off")
    ax.plot(res["c_engine"] * 100, -res["szz_engine"] / (1 - res["c_engine"]) / 1e3, "k:", lw=1.0,
            label="KIMA engine / J")
    ax.set_xlabel("top-face compression [%]")
    ax.set_ylabel(r"$-\sigma_{zz}$ [kPa]")
    ax.set_title("laterally confined block pressed from the top" + (f" ({title})" if title else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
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
    ap.add_argument("--block", type=float, default=0.02,
                    help="also run both explicit engines on a block pressed to this compression (0: skip)")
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
    if a.block:
        b = compare_block(soil, compression=a.block)
        szz_e = b["engine"]["sig_final"][:, 2].mean()
        print(f"block pressed {a.block:.3f}: Kratos explicit sigma_zz {b['szz_kratos_at_end'] / 1e3:.2f} kPa, "
              f"engine {szz_e / 1e3:.2f} kPa (reaction/A {b['szz_engine'][-1] / 1e3:.2f} kPa), "
              f"ratio {b['ratio']:.5f}, 1/J {1 / b['J']:.5f}")
        print(f"wrote {plot_block(b, out / 'fe_peer_kratos_block.png', title=soil.name)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
