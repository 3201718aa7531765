"""Outputs of an FE run (docs/fe.md "Outputs").

* the history CSV: ``time_s`` first, SI-suffixed column names (``kinetic_J``,
  ``top_RF_z_N``, ``plate_u_z_m`` ...), one row per history interval, flushed
  row by row so that a run that stops keeps what it wrote;
* fields through meshio at chosen intervals: the reference node coordinates
  with point data ``displacement`` [m] and ``velocity`` [m/s] (ParaView: Warp
  By Vector) and cell data ``stress`` [Pa] (Voigt xx yy zz xy yz zx, tension
  positive), ``pressure`` p = -tr(sig)/3 [Pa], ``mises`` q [Pa],
  ``plastic_volumetric_strain`` (``state[:, 1]``, compaction positive) and
  ``plastic_dissipation`` [J/m^3] (``state[:, 0]``); as VTU files with a
  ParaView ``.pvd`` collection, or one XDMF time series (data inline as XML);
* a PNG of the deformed mesh coloured by plastic volumetric strain: the
  section on the mesh's lowest-y element layer (the symmetry plane of a
  half model, the face of a slab) and, for 3-D meshes, the top surface seen
  from above.
"""

import csv
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["HistoryWriter", "FieldWriter", "RunOutput", "field_data", "plot_deformed",
           "read_history"]


class HistoryWriter:
    """Append history rows to a CSV file (header from the first row's keys).

    Parameters
    ----------
    path : str or Path
        File to write (replaced).
    """

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "w", newline="")
        self._w = None
        self._cols = None

    def write(self, row):
        """Write one row (dict of column -> number); columns fixed by the first row."""
        if self._w is None:
            self._cols = list(row)
            self._w = csv.writer(self._fh)
            self._w.writerow(self._cols)
        self._w.writerow([f"{float(row.get(c, math.nan)):.10g}" for c in self._cols])
        self._fh.flush()

    def close(self):
        """Close the file."""
        if not self._fh.closed:
            self._fh.close()


def read_history(path):
    """Read a history CSV back as a dict of column -> float array."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    cols = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]]).reshape(-1, len(cols))
    return {c: data[:, k] for k, c in enumerate(cols)}


def field_data(sig, state, u, v):
    """Point and cell data dicts of one frame (see the module docstring)."""
    p = -(sig[:, 0] + sig[:, 1] + sig[:, 2]) / 3.0
    s = sig.copy()
    s[:, :3] += p[:, None]
    q = np.sqrt(1.5 * (s[:, 0] ** 2 + s[:, 1] ** 2 + s[:, 2] ** 2
                       + 2.0 * (s[:, 3] ** 2 + s[:, 4] ** 2 + s[:, 5] ** 2)))
    point = {"displacement": np.ascontiguousarray(u), "velocity": np.ascontiguousarray(v)}
    cell = {"stress": [np.ascontiguousarray(sig)], "pressure": [p], "mises": [q],
            "plastic_volumetric_strain": [np.ascontiguousarray(state[:, 1])],
            "plastic_dissipation": [np.ascontiguousarray(state[:, 0])]}
    return point, cell


class FieldWriter:
    """Field frames of a run through meshio (``fmt`` ``"vtu"`` or ``"xdmf"``).

    Parameters
    ----------
    directory : Path
        Output folder.
    name : str
        Base name: ``<name>_fields.pvd`` + ``<name>_fields/<name>_NNNN.vtu``, or
        ``<name>_fields.xdmf`` (data inline).
    mesh : Mesh
        The mesh (reference coordinates and connectivity).
    fmt : str
        ``"vtu"`` or ``"xdmf"``.
    """

    def __init__(self, directory, name, mesh, fmt="vtu"):
        import meshio
        self._meshio = meshio
        self.dir = Path(directory)
        self.name = name
        self.mesh = mesh
        self.fmt = fmt
        self.frames = []
        self.last_t = None
        self.cells = [("hexahedron", mesh.conn)]
        if fmt == "xdmf":
            from meshio.xdmf import TimeSeriesWriter
            self.path = self.dir / f"{name}_fields.xdmf"
            self._ts = TimeSeriesWriter(str(self.path), data_format="XML")  # meshio writes Binary data files into the working directory
            self._ts.__enter__()
            self._ts.write_points_cells(mesh.X, self.cells)
        else:
            self.path = self.dir / f"{name}_fields.pvd"
            (self.dir / f"{name}_fields").mkdir(parents=True, exist_ok=True)

    def write(self, t, sig, state, u, v):
        """Write the frame at time ``t`` [s] (a repeated time is skipped)."""
        if self.last_t is not None and t <= self.last_t:
            return
        point, cell = field_data(sig, state, u, v)
        if self.fmt == "xdmf":
            self._ts.write_data(t, point_data=point, cell_data=cell)
        else:
            rel = f"{self.name}_fields/{self.name}_{len(self.frames):04d}.vtu"
            m = self._meshio.Mesh(self.mesh.X, self.cells, point_data=point, cell_data=cell)
            m.write(self.dir / rel)
            self.frames.append((t, rel))
            self._write_pvd()
        self.last_t = t

    def _write_pvd(self):
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                 "  <Collection>"]
        for t, rel in self.frames:
            lines.append(f'    <DataSet timestep="{t:.9g}" group="" part="0" file={quoteattr(rel)}/>')
        lines += ["  </Collection>", "</VTKFile>", ""]
        self.path.write_text("\n".join(lines))

    def close(self):
        """Finish the collection."""
        if self.fmt == "xdmf" and self._ts is not None:
            self._ts.__exit__(None, None, None)
            self._ts = None


def plot_deformed(path, mesh, u, values, title="", label="plastic volumetric strain [-]"):
    """PNG of the deformed mesh coloured by an element value.

    Parameters
    ----------
    path : str or Path
        PNG file.
    mesh : Mesh
        Mesh (reference coordinates).
    u : (nn, 3) array
        Displacements [m] (drawn at true scale).
    values : (ne,) array
        Element values for the colour (e.g. ``state[:, 1]``).
    title : str
        Figure title.
    label : str
        Colour-bar label.

    Returns
    -------
    Path
    """
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    x = mesh.X + u
    c = mesh.centroids()
    ymin = c[:, 1].min()
    layer = np.flatnonzero(np.isclose(c[:, 1], ymin, atol=1e-9 + 1e-6 * np.ptp(mesh.X[:, 1])))
    three_d = not mesh.plane_strain and np.unique(np.round(c[:, 1], 12)).size > 1
    vals = np.asarray(values, dtype=float)
    vmin, vmax = float(np.nanmin(vals)), float(np.nanmax(vals))
    if not vmax > vmin:
        vmax = vmin + max(1e-12, abs(vmin) * 1e-6)
    ncols = 2 if three_d else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 4.8), squeeze=False)
    ax = axes[0, 0]
    face = mesh.conn[layer][:, [0, 1, 5, 4]]                  # the y- face: x-z polygon
    polys = x[face][:, :, [0, 2]]
    pc = PolyCollection(polys, array=vals[layer], cmap="viridis", edgecolors="k",
                        linewidths=0.2)
    pc.set_clim(vmin, vmax)
    ax.add_collection(pc)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    yface = float(mesh.X[mesh.conn[layer][:, [0, 1, 5, 4]], 1].min())
    ax.set_title(f"y- faces of the lowest-y element layer, y = {yface:.4g} m (deformed, true "
                 "scale)", fontsize=9)
    ax.xaxis.set_major_locator(plt.MaxNLocator(5))
    fig.colorbar(pc, ax=ax, label=label, shrink=0.85)
    if three_d:
        ax2 = axes[0, 1]
        # elements of the top layer: their z+ face seen from above
        zc = c[:, 2]
        zlay = np.unique(np.round(zc, 12))
        top = np.flatnonzero(np.isclose(zc, zlay[-1], atol=1e-9))
        f2 = mesh.conn[top][:, [4, 5, 6, 7]]
        pc2 = PolyCollection(x[f2][:, :, [0, 1]], array=vals[top], cmap="viridis",
                             edgecolors="k", linewidths=0.2)
        pc2.set_clim(vmin, vmax)
        ax2.add_collection(pc2)
        ax2.autoscale_view()
        ax2.set_aspect("equal")
        ax2.set_xlabel("x [m]")
        ax2.set_ylabel("y [m]")
        ax2.set_title("top element layer seen from +z", fontsize=9)
        ax2.xaxis.set_major_locator(plt.MaxNLocator(5))
        fig.colorbar(pc2, ax=ax2, label=label, shrink=0.85)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


class RunOutput:
    """The files of one run: history CSV, field frames, final PNG.

    Parameters
    ----------
    settings : ExplicitSettings
        ``output_dir``, ``name``, ``field_format``, ``png``.
    mesh : Mesh
        The mesh.
    """

    def __init__(self, settings, mesh):
        self.dir = Path(settings.output_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.name = settings.name
        self.mesh = mesh
        self.png = settings.png
        self.hist = HistoryWriter(self.dir / f"{self.name}_history.csv")
        self.fields = FieldWriter(self.dir, self.name, mesh, settings.field_format)
        self._closed = False

    def history(self, row):
        """Append a history row."""
        self.hist.write(row)

    def field(self, t, eng):
        """Write a field frame of the engine's current state."""
        self.fields.write(t, eng.sig, eng.state, eng.u, eng.v)

    def close(self):
        """Close the history and field files (also after an instability)."""
        if not self._closed:
            self.hist.close()
            self.fields.close()
            self._closed = True

    def finish(self, eng):
        """Close and write the PNG; return the dict of written paths."""
        self.close()
        files = {"history": self.hist.path, "fields": self.fields.path}
        if self.png:
            t = self.fields.last_t or 0.0
            pv = eng.state[:, 1]
            files["png"] = plot_deformed(
                self.dir / f"{self.name}_deformed.png", self.mesh, eng.u, pv,
                title=f"{self.name}: t = {t:.4g} s, plastic volumetric strain "
                      f"max {pv.max():.3g}")
        return files
