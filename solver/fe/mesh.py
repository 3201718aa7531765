"""Structured, graded hexahedral meshes built in code (docs/fe.md "Meshes").

A :class:`Mesh` holds the reference node coordinates ``X (nn, 3)`` [m], the
connectivity ``conn (ne, 8)`` in VTK_HEXAHEDRON order (bottom face z-
counter-clockwise seen from +z, then the top face), the element material
index ``elem_mat (ne,)`` and named node and element sets.

Builders:

* :func:`graded_axis` -- 1-D node coordinates, uniform ``h_fine`` inside a fine
  zone (under the contact) growing geometrically (ratio <= ``growth``) to
  ``h_coarse`` away from it.  The seed's soil meshes use 5 mm under the
  contact and 10 mm elsewhere (seed ch. 5.2.2, Fig. 5.7).
* :func:`box_mesh` -- the tensor-product hex mesh of three coordinate arrays.
* :func:`soil_block` -- a soil block ``[x0, x1] x [y0, y1] x [-depth, 0]``
  (z up, undisturbed surface at z = 0) graded fine under a contact zone.
* :func:`plane_strain_slab` -- one element layer in y whose out-of-plane motion
  the engine holds (plane strain in x-z) on the same hex kernel.

>>> xs = graded_axis(0.0, 0.1, 0.005, 0.01, fine=(0.0, 0.04))
>>> float(xs[0]), float(xs[-1]), bool(np.all(np.diff(xs) <= 0.01 + 1e-12))
(0.0, 0.1, True)
>>> m = box_mesh(np.linspace(0, 1, 3), np.linspace(0, 1, 2), np.linspace(0, 1, 2))
>>> m.n_nodes, m.n_elements, sorted(m.node_sets)[:2]
(12, 2, ['all', 'xmax'])
"""

from dataclasses import dataclass, field

import numpy as np

from ..errors import KimaValueError
from ..model import check_finite as _finite

__all__ = ["Mesh", "graded_axis", "box_mesh", "soil_block", "plane_strain_slab",
           "hex_volumes", "MAX_ELEMENTS"]

#: Largest mesh the builders accept (about 20 GB of engine arrays at the
#: measured ~1 kB per element would not fit the 24 GB machine with margin).
MAX_ELEMENTS = 5_000_000

# Parent-cube corner signs of the VTK_HEXAHEDRON node order.
_XI = np.array([-1, 1, 1, -1, -1, 1, 1, -1], dtype=np.float64)
_ETA = np.array([-1, -1, 1, 1, -1, -1, 1, 1], dtype=np.float64)
_ZETA = np.array([-1, -1, -1, -1, 1, 1, 1, 1], dtype=np.float64)


def _steps(length, h0, h1, growth):
    """Element lengths covering ``length`` growing from ``h0`` by ``growth`` up to ``h1``."""
    steps = []
    h = h0
    total = 0.0
    while total < length * (1.0 - 1e-9):
        h = min(h * growth, h1)
        steps.append(h)
        total += h
    steps = np.asarray(steps)
    # scale to hit the end exactly; the last (coarse) step absorbs most of it
    return steps * (length / steps.sum())


def graded_axis(a, b, h_fine, h_coarse, fine=None, growth=1.25):
    """Node coordinates [m] on ``[a, b]``: fine in a zone, coarse away from it.

    Parameters
    ----------
    a, b : float
        Ends of the axis [m], ``a < b``.
    h_fine : float
        Element length inside the fine zone [m] (seed: 5 mm under the contact).
    h_coarse : float
        Largest element length away from it [m] (seed: 10 mm), ``>= h_fine``.
    fine : (float, float) or None
        The fine zone ``(f0, f1)`` inside ``[a, b]`` [m]; ``None``: the whole axis fine.
    growth : float
        Largest ratio of neighbouring element lengths outside the fine zone (>= 1).

    Returns
    -------
    numpy.ndarray
        Increasing node coordinates, first ``a``, last ``b``.

    Raises
    ------
    KimaValueError
        A non-finite or non-positive size, ``h_fine > h_coarse``, a fine zone outside
        ``[a, b]`` or ``growth < 1``.
    """
    a, b = _finite("a", a), _finite("b", b)
    h_fine, h_coarse = _finite("h_fine", h_fine), _finite("h_coarse", h_coarse)
    growth = _finite("growth", growth)
    if not b > a:
        raise KimaValueError("b", f"must exceed a = {a}, got {b}")
    if h_fine <= 0.0:
        raise KimaValueError("h_fine", f"must be > 0 m, got {h_fine}")
    if h_coarse < h_fine:
        raise KimaValueError("h_coarse", f"must be >= h_fine = {h_fine} m, got {h_coarse}")
    if growth < 1.0:
        raise KimaValueError("growth", f"must be >= 1, got {growth}")
    if fine is None:
        f0, f1 = a, b
    else:
        f0, f1 = _finite("fine[0]", fine[0]), _finite("fine[1]", fine[1])
        if not (a <= f0 < f1 <= b):
            raise KimaValueError("fine", f"zone ({f0}, {f1}) must lie inside [{a}, {b}] "
                                 "with f0 < f1")
    n_f = max(1, int(round((f1 - f0) / h_fine)))
    core = np.linspace(f0, f1, n_f + 1)
    hf = (f1 - f0) / n_f
    parts = [core]
    if f1 < b:
        parts.append(f1 + np.cumsum(_steps(b - f1, hf, max(h_coarse, hf), growth)))
    if f0 > a:
        parts.insert(0, (f0 - np.cumsum(_steps(f0 - a, hf, max(h_coarse, hf), growth)))[::-1])
    xs = np.concatenate(parts)
    xs[0], xs[-1] = a, b
    keep = np.concatenate([[True], np.diff(xs) > 1e-12 * (b - a)])
    return xs[keep]


def hex_volumes(X, conn):
    """Exact volumes [m^3] of trilinear hexahedra (VTK order).

    Parameters
    ----------
    X : (nn, 3) array
        Node coordinates [m].
    conn : (ne, 8) int array
        Connectivity.

    Returns
    -------
    numpy.ndarray
        ``(ne,)`` volumes; negative or zero for inverted or degenerate elements.

    Uses the closed form of the volume of a trilinear map
    ``x = sum_k a_k phi_k(xi)``: ``V = 8 [a1,a2,a3] + 8/3 ([a2,a4,a6] - [a1,a5,a6] - [a3,a4,a5])``
    (Flanagan & Belytschko 1981; docs/fe.md).

    >>> X = np.array([[0,0,0],[2,0,0],[2,1,0],[0,1,0],[0,0,3],[2,0,3],[2,1,3],[0,1,3]], float)
    >>> float(hex_volumes(X, np.arange(8)[None, :])[0])
    6.0
    """
    xe = X[conn]                                # (ne, 8, 3)
    g = np.stack([_XI, _ETA, _ZETA, _ETA * _ZETA, _ZETA * _XI, _XI * _ETA])  # (6, 8)
    a = np.einsum("kI,eIi->eki", g, xe) / 8.0   # a1..a6
    a1, a2, a3, a4, a5, a6 = (a[:, k] for k in range(6))

    def trip(p, q, r):
        return np.einsum("ei,ei->e", p, np.cross(q, r))
    return 8.0 * trip(a1, a2, a3) + 8.0 / 3.0 * (trip(a2, a4, a6) - trip(a1, a5, a6)
                                                 - trip(a3, a4, a5))


@dataclass
class Mesh:
    """A hexahedral mesh (SI, reference configuration).

    Attributes
    ----------
    X : (nn, 3) float64 array
        Reference node coordinates [m].
    conn : (ne, 8) int64 array
        VTK_HEXAHEDRON connectivity.
    elem_mat : (ne,) int64 array
        Material index of each element (row of the engine's props table).
    node_sets, elem_sets : dict of str -> int64 array
        Named sets; builders add ``all xmin xmax ymin ymax zmin zmax`` (node sets) and ``all``.
    plane_strain : bool
        True for a slab of one element layer in y: the engine holds v_y = 0 at every node.
    """

    X: np.ndarray
    conn: np.ndarray
    elem_mat: np.ndarray = None
    node_sets: dict = field(default_factory=dict)
    elem_sets: dict = field(default_factory=dict)
    plane_strain: bool = False

    def __post_init__(self):
        self.X = np.ascontiguousarray(self.X, dtype=np.float64)
        self.conn = np.ascontiguousarray(self.conn, dtype=np.int64)
        if self.X.ndim != 2 or self.X.shape[1] != 3:
            raise KimaValueError("X", f"must have shape (nn, 3), got {self.X.shape}")
        if self.conn.ndim != 2 or self.conn.shape[1] != 8:
            raise KimaValueError("conn", f"must have shape (ne, 8), got {self.conn.shape}")
        if self.conn.shape[0] == 0:
            raise KimaValueError("conn", "the mesh has no elements")
        if self.conn.shape[0] > MAX_ELEMENTS:
            raise KimaValueError("conn", f"{self.conn.shape[0]} elements exceed the limit "
                                 f"MAX_ELEMENTS = {MAX_ELEMENTS}")
        if not np.all(np.isfinite(self.X)):
            bad = int(np.argwhere(~np.isfinite(self.X))[0, 0])
            raise KimaValueError("X", f"node {bad} has a non-finite coordinate")
        if self.conn.min() < 0 or self.conn.max() >= self.X.shape[0]:
            raise KimaValueError("conn", f"node index outside 0..{self.X.shape[0] - 1}")
        if self.elem_mat is None:
            self.elem_mat = np.zeros(self.conn.shape[0], dtype=np.int64)
        self.elem_mat = np.ascontiguousarray(self.elem_mat, dtype=np.int64)
        if self.elem_mat.shape != (self.conn.shape[0],):
            raise KimaValueError("elem_mat", f"must have shape ({self.conn.shape[0]},)")
        vol = hex_volumes(self.X, self.conn)
        if not np.all(vol > 0.0):
            bad = int(np.argmin(vol))
            raise KimaValueError("conn", f"element {bad} has volume {vol[bad]:.3e} m^3 <= 0 "
                                 "(inverted or degenerate; VTK node order expected)")
        if "all" not in self.node_sets:
            self.node_sets["all"] = np.arange(self.X.shape[0], dtype=np.int64)
        if "all" not in self.elem_sets:
            self.elem_sets["all"] = np.arange(self.conn.shape[0], dtype=np.int64)

    @property
    def n_nodes(self):
        """Number of nodes."""
        return self.X.shape[0]

    @property
    def n_elements(self):
        """Number of elements."""
        return self.conn.shape[0]

    def volumes(self):
        """Reference element volumes [m^3], ``(ne,)``."""
        return hex_volumes(self.X, self.conn)

    def centroids(self):
        """Reference element centres [m], ``(ne, 3)`` (mean of the 8 nodes)."""
        return self.X[self.conn].mean(axis=1)

    def nodes_in_box(self, lo, hi, tol=1e-9):
        """Indices of nodes with ``lo - tol <= X <= hi + tol`` componentwise [m]."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        ok = np.all((self.X >= lo - tol) & (self.X <= hi + tol), axis=1)
        return np.flatnonzero(ok).astype(np.int64)

    def elements_in_box(self, lo, hi, tol=1e-9):
        """Indices of elements whose centre lies in the box ``[lo, hi]`` [m]."""
        c = self.centroids()
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        ok = np.all((c >= lo - tol) & (c <= hi + tol), axis=1)
        return np.flatnonzero(ok).astype(np.int64)

    def add_node_set(self, name, nodes):
        """Add (or replace) a node set; indices are checked."""
        nodes = np.unique(np.asarray(nodes, dtype=np.int64))
        if nodes.size and (nodes.min() < 0 or nodes.max() >= self.n_nodes):
            raise KimaValueError(f"node_sets[{name!r}]", "node index out of range")
        self.node_sets[name] = nodes
        return nodes

    def add_elem_set(self, name, elems):
        """Add (or replace) an element set; indices are checked."""
        elems = np.unique(np.asarray(elems, dtype=np.int64))
        if elems.size and (elems.min() < 0 or elems.max() >= self.n_elements):
            raise KimaValueError(f"elem_sets[{name!r}]", "element index out of range")
        self.elem_sets[name] = elems
        return elems

    def surface_faces(self, node_set="zmax"):
        """Element faces lying in a node set: ``(nf, 4)`` node indices, outward order.

        Used by contact providers (soil surface ``zmax``).  A face belongs to the set
        when all four of its nodes do.
        """
        faces = ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6),
                 (3, 0, 4, 7))
        inset = np.zeros(self.n_nodes, dtype=bool)
        inset[self.node_sets[node_set]] = True
        out = []
        for f in faces:
            fc = self.conn[:, f]
            out.append(fc[np.all(inset[fc], axis=1)])
        return np.concatenate(out)


def box_mesh(xs, ys, zs, elem_mat=None):
    """Tensor-product hex mesh of node coordinates ``xs, ys, zs`` [m] (each increasing).

    Node ``(i, j, k)`` has index ``i + nx (j + ny k)``; element ``(i, j, k)``
    index ``i + (nx-1) (j + (ny-1) k)``.  Node sets ``xmin ... zmax`` are the six faces.

    Parameters
    ----------
    xs, ys, zs : 1-D arrays
        Strictly increasing node coordinates [m], at least two each.
    elem_mat : (ne,) int array, optional
        Material index per element (default 0).

    Returns
    -------
    Mesh
    """
    axes = []
    for name, c in (("xs", xs), ("ys", ys), ("zs", zs)):
        c = np.asarray(c, dtype=np.float64).ravel()
        if c.size < 2:
            raise KimaValueError(name, "needs at least two node coordinates")
        if not np.all(np.isfinite(c)):
            raise KimaValueError(name, "coordinates must be finite")
        if not np.all(np.diff(c) > 0.0):
            raise KimaValueError(name, "coordinates must increase strictly")
        axes.append(c)
    xs, ys, zs = axes
    nx, ny, nz = xs.size, ys.size, zs.size
    ne = (nx - 1) * (ny - 1) * (nz - 1)
    if ne > MAX_ELEMENTS:
        raise KimaValueError("mesh size", f"{ne} elements exceed MAX_ELEMENTS = {MAX_ELEMENTS}")
    Z, Y, Xc = np.meshgrid(zs, ys, xs, indexing="ij")
    X = np.column_stack([Xc.ravel(), Y.ravel(), Z.ravel()])
    i, j, k = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij")
    i, j, k = (a.transpose(2, 1, 0).ravel() for a in (i, j, k))

    def nid(a, b, c):
        return a + nx * (b + ny * c)
    conn = np.column_stack([nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k),
                            nid(i, j + 1, k), nid(i, j, k + 1), nid(i + 1, j, k + 1),
                            nid(i + 1, j + 1, k + 1), nid(i, j + 1, k + 1)]).astype(np.int64)
    I, J, K = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    I, J, K = (a.transpose(2, 1, 0).ravel() for a in (I, J, K))
    sets = {"xmin": I == 0, "xmax": I == nx - 1, "ymin": J == 0, "ymax": J == ny - 1,
            "zmin": K == 0, "zmax": K == nz - 1}
    node_sets = {k_: np.flatnonzero(v).astype(np.int64) for k_, v in sets.items()}
    return Mesh(X=X, conn=conn, elem_mat=elem_mat, node_sets=node_sets)


def soil_block(length, width, depth, h_fine=0.005, h_coarse=0.01, fine_x=None, fine_y=None,
               fine_depth=None, growth=1.25, x0=None, y0=None):
    """Soil block ``[x0, x0+length] x [y0, y0+width] x [-depth, 0]`` graded under a contact.

    Parameters
    ----------
    length, width, depth : float
        Block size [m] in x, y and z (surface at z = 0, z up).
    h_fine, h_coarse : float
        Element sizes under the contact and far away [m] (seed: 5 and 10 mm).
    fine_x, fine_y : (float, float) or None
        Fine zone in x and y [m] (absolute coordinates); ``None``: the whole axis fine.
    fine_depth : float or None
        Depth [m] of the fine layer below the surface; ``None``: the whole depth fine.
    growth : float
        Largest ratio of neighbouring element lengths.
    x0, y0 : float or None
        Lower corner in x and y [m]; default centred on 0 (``-length/2``, ``-width/2``).

    Returns
    -------
    Mesh
        With node sets ``xmin ... zmax`` (``zmax`` = the soil surface).
    """
    length, width, depth = (_finite(n, v) for n, v in
                            (("length", length), ("width", width), ("depth", depth)))
    for n, v in (("length", length), ("width", width), ("depth", depth)):
        if v <= 0.0:
            raise KimaValueError(n, f"must be > 0 m, got {v}")
    x0 = -0.5 * length if x0 is None else _finite("x0", x0)
    y0 = -0.5 * width if y0 is None else _finite("y0", y0)
    xs = graded_axis(x0, x0 + length, h_fine, h_coarse, fine_x, growth)
    ys = graded_axis(y0, y0 + width, h_fine, h_coarse, fine_y, growth)
    fz = None if fine_depth is None else (-_finite("fine_depth", fine_depth), 0.0)
    if fz is not None and not (0.0 < -fz[0] <= depth):
        raise KimaValueError("fine_depth", f"must be in (0, depth = {depth}] m, got {-fz[0]}")
    zs = graded_axis(-depth, 0.0, h_fine, h_coarse, fz, growth)
    return box_mesh(xs, ys, zs)


def plane_strain_slab(xs, zs, thickness=None):
    """A plane-strain slab in x-z: one hex layer ``0 <= y <= thickness``.

    The engine holds the y-velocity of every node of a slab (``Mesh.plane_strain``),
    so the x-z motion is plane strain on the 3-D hex kernel; forces are per
    slab thickness (divide by ``thickness`` for per metre).

    Parameters
    ----------
    xs, zs : 1-D arrays
        Increasing node coordinates [m] (e.g. from :func:`graded_axis`).
    thickness : float or None
        Slab thickness [m]; default the smallest element length in x and z (cubic
        elements keep the critical time step of the 3-D mesh).

    Returns
    -------
    Mesh
    """
    xs = np.asarray(xs, float)
    zs = np.asarray(zs, float)
    if thickness is None:
        thickness = float(min(np.diff(xs).min(), np.diff(zs).min()))
    thickness = _finite("thickness", thickness)
    if thickness <= 0.0:
        raise KimaValueError("thickness", f"must be > 0 m, got {thickness}")
    m = box_mesh(xs, np.array([0.0, thickness]), zs)
    m.plane_strain = True
    return m
