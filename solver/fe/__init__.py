"""Offline explicit FE module (seed ch. 5): graded hex meshes, the one-point hexahedron with
Flanagan-Belytschko hourglass control, soil and tire materials, central-difference dynamics,
outputs (docs/fe.md, docs/fe_materials.md).

Layout along the computation: :mod:`.mesh` -> :mod:`.element` -> materials
(:mod:`.material`, :mod:`.soilfile`) -> contact providers -> :mod:`.explicit` ->
:mod:`.output`.

>>> from solver.fe import graded_axis
>>> xs = graded_axis(0.0, 0.2, 0.005, 0.01, fine=(0.0, 0.05))
>>> h = np.diff(xs)                 # 5 mm under the contact, at most 10 mm away from it
>>> bool(np.allclose(h[:10], 0.005)), bool(h.max() <= 0.01), float(xs[-1])
(True, True, 0.2)
"""

import numpy as np  # noqa: F401  (doctest namespace)

from .explicit import ExplicitSettings, FEModel, FEResult, require_unscaled, run
from .material import Material, linear_elastic, mdpc, neo_hookean
from .mesh import Mesh, box_mesh, graded_axis, hex_volumes, plane_strain_slab, soil_block
from .output import plot_deformed, read_history
from .soilfile import FESoil, load_fe_soil

__all__ = ["Mesh", "graded_axis", "box_mesh", "soil_block", "plane_strain_slab", "hex_volumes",
           "FEModel", "ExplicitSettings", "FEResult", "run", "require_unscaled",
           "plot_deformed", "read_history", "Material", "linear_elastic", "neo_hookean", "mdpc",
           "FESoil", "load_fe_soil"]
