"""Campaign files of the gap diagnosis: reading and validation (docs/design.md §8).

A steady campaign is a CSV with one row per steady operating point.  Lines
starting with ``#`` are comments.  Columns (SI, names fixed by docs/design.md §8):

=================  ========  ===============================================
column             required  meaning
=================  ========  ===============================================
``load_N``         yes       wheel load [N], > 0
``slip``           yes       longitudinal slip [-], eq. (4.22), in [-1, 1]
``slip_angle_deg`` yes       slip angle [deg], eq. (4.25), |a| < 90
``inflation_kPa``  no        inflation pressure [kPa], > 0
``speed_mps``      no        travel speed [m/s], >= 0 (default 1.0)
``pass``           no        pass number over the same track, integer >= 1
``group``          no        label of a test group (any text)
``towed``          no        1: free-rolling towed wheel (the base solves My = 0
                             for the slip; the ``slip`` cell is then ignored)
``Fx_N`` ...       >= 1      measured channels: ``Fx_N``, ``Fy_N``, ``Mz_Nm``,
                             ``My_Nm``, ``sinkage_m``, ``rut_depth_m``
=================  ========  ===============================================

``rut_depth_m`` (plastic rut depth after the wheel has passed) is an extra
channel of this package, compared with the model's ``rut_depth``; it is not
the same quantity as ``sinkage_m`` (the contact's lowest point under load).

Every cell of a numeric column must be a finite number; a missing column, a
non-numeric cell or a NaN raises :class:`~solver.errors.KimaFileError` naming
the file, the data row (1-based), the line and the column.  The file is
only read, never written.
"""

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KimaFileError

__all__ = ["Campaign", "load_campaign", "combine", "REQUIRED", "OPTIONAL", "CHANNELS",
           "OPERATING_VARIABLES"]

REQUIRED = ("load_N", "slip", "slip_angle_deg")
OPTIONAL = ("inflation_kPa", "speed_mps", "pass", "group", "towed")
#: Measured channels the diagnosis knows (docs/design.md §8 plus ``rut_depth_m``).
CHANNELS = ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m", "rut_depth_m")
#: Operating variables used for regimes, folds and dependence ranking.
OPERATING_VARIABLES = ("slip", "slip_angle_deg", "load_N", "inflation_kPa", "speed_mps", "pass")

_DEFAULT_SPEED = 1.0


@dataclass
class Campaign:
    """Validated steady campaign (arrays of length ``n``).

    Attributes
    ----------
    ops : dict of str -> ndarray
        Operating variables (``load_N`` [N], ``slip`` [-], ``slip_angle_deg`` [deg],
        ``inflation_kPa`` [kPa] (NaN where not given), ``speed_mps`` [m/s], ``pass`` [-],
        ``towed`` [0/1]).
    group : ndarray of str
        Group label per row (``""`` where not given).
    meas : dict of str -> ndarray
        Measured channels; NaN where a channel was not measured (only possible
        after :func:`combine` of files with different channels).
    given : set of str
        Optional columns present in at least one file.
    sources : list of str
        File names.
    """

    ops: dict
    group: np.ndarray
    meas: dict
    given: set = field(default_factory=set)
    sources: list = field(default_factory=list)

    @property
    def n(self):
        """Number of operating points."""
        return int(self.ops["load_N"].size)

    @property
    def channels(self):
        """Measured channels, in :data:`CHANNELS` order."""
        return [c for c in CHANNELS if c in self.meas]

    def mask(self, channel):
        """Boolean array: rows where ``channel`` was measured."""
        return np.isfinite(self.meas[channel])

    def varying(self, name, min_levels=2):
        """True if operating variable ``name`` takes at least ``min_levels`` distinct values."""
        v = self.ops[name]
        v = v[np.isfinite(v)]
        return np.unique(np.round(v, 9)).size >= min_levels

    def subset(self, rows):
        """Campaign of the rows selected by a boolean or index array."""
        return Campaign({k: v[rows] for k, v in self.ops.items()}, self.group[rows],
                        {k: v[rows] for k, v in self.meas.items()}, set(self.given), list(self.sources))


def _parse_float(text, path, row, line, col):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise KimaFileError(f"{path}: data row {row} (line {line}), column {col!r}: "
                            f"non-numeric value {text!r}") from None
    if not math.isfinite(v):
        raise KimaFileError(f"{path}: data row {row} (line {line}), column {col!r}: "
                            f"value {text!r} is not finite (NaN/inf are not allowed)")
    return v


_RANGES = {
    "load_N": (lambda v: v > 0.0, "must be > 0 N"),
    "slip": (lambda v: -1.0 <= v <= 1.0, "must be in [-1, 1]"),
    "slip_angle_deg": (lambda v: abs(v) < 90.0, "must satisfy |slip_angle_deg| < 90"),
    "inflation_kPa": (lambda v: v > 0.0, "must be > 0 kPa"),
    "speed_mps": (lambda v: v >= 0.0, "must be >= 0 m/s"),
    "pass": (lambda v: v >= 1.0 and float(v).is_integer(), "must be an integer >= 1"),
    "towed": (lambda v: v in (0.0, 1.0), "must be 0 or 1"),
}


def _read_rows(path):
    """Return (header, [(line_number, cells)]) of a CSV with '#' comments."""
    path = Path(path)
    if not path.is_file():
        raise KimaFileError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise KimaFileError(f"{path}: cannot read ({exc})") from None
    rows = []
    header = None
    for lineno, cells in enumerate(csv.reader(text.splitlines()), start=1):
        if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header = cells
            continue
        rows.append((lineno, cells))
    if header is None:
        raise KimaFileError(f"{path}: no header line")
    return header, rows


def load_campaign(path, allow_time=False):
    """Read and validate a steady campaign CSV (never modifies the file).

    Parameters
    ----------
    path : str or Path
        CSV file (format in the module docstring).
    allow_time : bool
        Accept a ``time_s`` column (time-series runs, :mod:`solver.gap.transient`);
        it is returned in ``ops["time_s"]``.

    Returns
    -------
    Campaign

    Raises
    ------
    KimaFileError
        Missing column, non-numeric or non-finite cell, value out of range,
        ragged row; the message names row, line and column.
    """
    header, rows = _read_rows(path)
    dup = {h for h in header if header.count(h) > 1}
    if dup:
        raise KimaFileError(f"{path}: duplicate column(s) {sorted(dup)}")
    for col in REQUIRED:
        if col not in header:
            raise KimaFileError(f"{path}: missing required column {col!r} (columns: {header})")
    channels = [c for c in CHANNELS if c in header]
    if not channels:
        raise KimaFileError(f"{path}: no measured channel; need at least one of {list(CHANNELS)}")
    if "time_s" in header and not allow_time:
        raise KimaFileError(f"{path}: column 'time_s' found: this is a time-series run; "
                            "give it to the transient diagnosis (see docs/gap.md)")
    if not rows:
        raise KimaFileError(f"{path}: no data rows")
    numeric = [c for c in REQUIRED + OPTIONAL + tuple(channels) + ("time_s",)
               if c in header and c != "group"]
    idx = {c: header.index(c) for c in header}
    vals = {c: np.empty(len(rows)) for c in numeric}
    group = np.array([""] * len(rows), dtype=object)
    for r, (lineno, cells) in enumerate(rows, start=1):
        if len(cells) != len(header):
            raise KimaFileError(f"{path}: data row {r} (line {lineno}) has {len(cells)} cells, "
                                f"header has {len(header)}")
        for c in numeric:
            v = _parse_float(cells[idx[c]], path, r, lineno, c)
            if c in _RANGES and not _RANGES[c][0](v):
                raise KimaFileError(f"{path}: data row {r} (line {lineno}), column {c!r}: "
                                    f"{_RANGES[c][1]}, got {v}")
            vals[c][r - 1] = v
        if "group" in idx:
            group[r - 1] = cells[idx["group"]]
    n = len(rows)
    ops = {c: vals[c] for c in REQUIRED}
    ops["inflation_kPa"] = vals.get("inflation_kPa", np.full(n, np.nan))
    ops["speed_mps"] = vals.get("speed_mps", np.full(n, _DEFAULT_SPEED))
    ops["pass"] = vals.get("pass", np.ones(n))
    ops["towed"] = vals.get("towed", np.zeros(n))
    if "time_s" in vals:
        ops["time_s"] = vals["time_s"]
    given = {c for c in OPTIONAL if c in header}
    return Campaign(ops, group.astype(str), {c: vals[c] for c in channels}, given, [str(path)])


def combine(campaigns):
    """Stack campaigns row-wise; a channel missing in one file is NaN (unmeasured) there.

    Group labels get the file's stem as prefix when several files are combined
    and a file has no ``group`` column, so that each file is its own group.
    """
    campaigns = list(campaigns)
    if len(campaigns) == 1:
        return campaigns[0]
    keys = set().union(*(c.ops.keys() for c in campaigns))
    chans = [c for c in CHANNELS if any(c in k.meas for k in campaigns)]
    ops = {}
    for k in keys:
        ops[k] = np.concatenate([c.ops[k] if k in c.ops else np.full(c.n, np.nan) for c in campaigns])
    meas = {ch: np.concatenate([c.meas[ch] if ch in c.meas else np.full(c.n, np.nan) for c in campaigns])
            for ch in chans}
    groups = []
    for c in campaigns:
        if "group" in c.given:
            groups.append(c.group)
        else:
            groups.append(np.array([Path(c.sources[0]).stem] * c.n))
    given = set().union(*(c.given for c in campaigns)) | {"group"}
    return Campaign(ops, np.concatenate(groups).astype(str), meas, given,
                    [s for c in campaigns for s in c.sources])
