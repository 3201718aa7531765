"""The MF table file: schema, reading, validation, writing and packing for the kernels.

A table is a CSV file (``#`` comment lines allowed anywhere), one row per
(source, inflation, load, quantity).  The schema is documented in
``docs/mf.md``; :data:`COLUMNS` lists the columns in file order.  All values
SI (N, Pa, m, rad); the only non-SI columns accepted are the explicitly
suffixed ``inflation_kPa`` and ``load_kN`` (instead of, never besides,
``inflation_Pa`` and ``load_N``).
"""

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KimaFileError, KimaValueError
from . import kernels as K

__all__ = ["COLUMNS", "REQUIRED", "QUANTITIES", "SOURCES", "MFTable", "load_table", "write_table"]

QUANTITIES = ("fx", "fy", "mz")
SOURCES = ("kima", "fe", "measured")
MF_COLS = ("D", "C", "B", "E", "Ea", "Sh", "Sv", "A", "nb")
W_COLS = ("wB1", "wB2", "wB3", "wC", "wE", "wS", "wV")
LAW_COLS = ("a_total", "n_total", "a_soil", "n_soil")
INFO_COLS = ("x_min", "x_max", "R2", "rmse", "max_abs")
COLUMNS = ("quantity", "source", "inflation_Pa", "load_N") + MF_COLS + W_COLS + LAW_COLS + INFO_COLS + ("note",)
REQUIRED = ("quantity", "source", "inflation_Pa", "load_N", "D", "C", "B", "E") + LAW_COLS
#: defaults of the optional numeric columns (blank cell -> default)
DEFAULTS = dict(Ea=0.0, Sh=0.0, Sv=0.0, A=0.0, nb=1.0, wB1=0.0, wB2=0.0, wB3=0.0, wC=1.0, wE=0.0,
                wS=0.0, wV=0.0,
                x_min=math.nan, x_max=math.nan, R2=math.nan, rmse=math.nan, max_abs=math.nan)
_SUFFIXED = {"inflation_kPa": ("inflation_Pa", 1e3), "load_kN": ("load_N", 1e3)}
_NUMERIC = set(COLUMNS) - {"quantity", "source", "note"}


def _where(path, line, col=None):
    s = f"{path}: row at line {line}"
    return s + (f", column {col!r}" if col else "")


_PARTIAL_HINT = ("; a partial table (fitted from a campaign without some of Fx_N, Fy_N, sinkage_m) "
                 "is read with load_table(..., partial=True), and MF mode needs fx and fy rows and the "
                 "vertical law")


def _parse_rows(path, text_lines, partial=False):
    """Parse CSV lines (comments skipped) into records; errors name line and column.

    With ``partial`` the vertical-law columns may be blank (NaN: no law fitted).
    """
    numbered = [(i + 1, ln) for i, ln in enumerate(text_lines)
                if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise KimaFileError(f"{path}: no header row (empty table)")
    reader = csv.reader([ln for _, ln in numbered])
    header = [h.strip() for h in next(reader)]
    hline = numbered[0][0]
    seen = set()
    for h in header:
        if h in seen:
            raise KimaFileError(f"{path}: header at line {hline}: column {h!r} appears twice")
        seen.add(h)
        if h not in COLUMNS and h not in _SUFFIXED:
            raise KimaFileError(f"{path}: header at line {hline}: unknown column {h!r} "
                                f"(columns are {', '.join(COLUMNS)})")
    for suf, (si, _) in _SUFFIXED.items():
        if suf in seen and si in seen:
            raise KimaFileError(f"{path}: header at line {hline}: both {suf!r} and {si!r} given")
    present = {(_SUFFIXED[h][0] if h in _SUFFIXED else h) for h in header}
    for r in REQUIRED:
        if r not in present:
            raise KimaFileError(f"{path}: header at line {hline}: required column {r!r} missing")
    records = []
    for (line, _), cells in zip(numbered[1:], reader):
        if len(cells) != len(header):
            raise KimaFileError(f"{_where(path, line)}: {len(cells)} cells, header has {len(header)}")
        rec = dict(DEFAULTS)
        rec["note"] = ""
        for h, cell in zip(header, cells):
            cell = cell.strip()
            key, factor = _SUFFIXED.get(h, (h, 1.0))
            if key in ("quantity", "source", "note"):
                rec[key] = cell
                continue
            if cell == "":
                if partial and key in LAW_COLS:
                    rec[key] = math.nan
                    continue
                if key in REQUIRED:
                    hint = _PARTIAL_HINT if key in LAW_COLS else ""
                    raise KimaFileError(f"{_where(path, line, h)}: empty (required){hint}")
                continue
            try:
                v = float(cell)
            except ValueError:
                raise KimaFileError(f"{_where(path, line, h)}: not a number: {cell!r}") from None
            if key not in INFO_COLS and not math.isfinite(v):
                raise KimaFileError(f"{_where(path, line, h)}: must be finite, got {cell!r}")
            rec[key] = v * factor
        rec["_line"] = line
        records.append(rec)
    if not records:
        raise KimaFileError(f"{path}: header but no data rows")
    return records


def _validate(path, records, partial=False):
    """Check values and the node structure; errors name the line and column.

    With ``partial`` a node may lack fx or fy rows and the vertical law may be NaN (not fitted).
    """
    for r in records:
        line = r.get("_line", "?")
        if r["quantity"] not in QUANTITIES:
            raise KimaFileError(f"{_where(path, line, 'quantity')}: must be one of {QUANTITIES}, "
                                f"got {r['quantity']!r}")
        if r["source"] not in SOURCES:
            raise KimaFileError(f"{_where(path, line, 'source')}: must be one of {SOURCES}, "
                                f"got {r['source']!r}")
        for c in ("inflation_Pa", "load_N", "a_total", "n_total", "a_soil", "n_soil"):
            if partial and c in LAW_COLS and math.isnan(r[c]):
                continue
            if not r[c] > 0.0:
                raise KimaFileError(f"{_where(path, line, c)}: must be > 0, got {r[c]}"
                                    + (_PARTIAL_HINT if c in LAW_COLS and math.isnan(r[c]) else ""))
        for c in MF_COLS + W_COLS + LAW_COLS:
            if partial and c in LAW_COLS and math.isnan(r[c]):
                continue
            if not math.isfinite(r[c]):
                raise KimaFileError(f"{_where(path, line, c)}: must be finite, got {r[c]}")
        if not 0.0 <= r["wC"] <= 1.0:
            raise KimaFileError(f"{_where(path, line, 'wC')}: must be in [0, 1], got {r['wC']}")
        if r["wB1"] < 0.0:
            raise KimaFileError(f"{_where(path, line, 'wB1')}: must be >= 0, got {r['wB1']}")
        if r["A"] != 0.0 and not r["nb"] > 0.0:
            raise KimaFileError(f"{_where(path, line, 'nb')}: must be > 0 with A != 0, got {r['nb']}")
        if r["wE"] > 1.0:
            raise KimaFileError(f"{_where(path, line, 'wE')}: must be <= 1, got {r['wE']}")
        if not -1.0 < r["Ea"] < 1.0:
            raise KimaFileError(f"{_where(path, line, 'Ea')}: must be in (-1, 1), got {r['Ea']}")
        if r["quantity"] != "fx" and r["wV"] != 0.0:
            raise KimaFileError(f"{_where(path, line, 'wV')}: must be 0 for {r['quantity']} "
                                f"(an offset would break the odd symmetry in slip angle)")
    seen = {}
    for r in records:
        key = (r["source"], r["quantity"], r["inflation_Pa"], r["load_N"])
        if key in seen:
            raise KimaFileError(f"{_where(path, r['_line'])}: duplicate of the row at line {seen[key]} "
                                f"(source {key[0]}, quantity {key[1]}, inflation {key[2]} Pa, load {key[3]} N)")
        seen[key] = r["_line"]
    nodes = {}
    for r in records:
        nodes.setdefault((r["source"], r["inflation_Pa"], r["load_N"]), []).append(r)
    for (src, p, L), rs in nodes.items():
        qs = {r["quantity"] for r in rs}
        for q in ("fx", "fy"):
            if q not in qs and not partial:
                raise KimaFileError(f"{path}: source {src}, inflation {p} Pa, load {L} N "
                                    f"(row at line {rs[0]['_line']}): no {q!r} row{_PARTIAL_HINT}")
        for r in rs[1:]:
            for c in LAW_COLS:
                if math.isnan(r[c]) and math.isnan(rs[0][c]):
                    continue
                if not math.isclose(r[c], rs[0][c], rel_tol=1e-9):
                    raise KimaFileError(f"{_where(path, r['_line'], c)}: vertical law differs from the "
                                        f"row at line {rs[0]['_line']} of the same node")


def _missing(records):
    """What a source's records lack for evaluation: ``fx rows``, ``fy rows``, ``vertical law``."""
    nodes = {}
    for r in records:
        nodes.setdefault((r["inflation_Pa"], r["load_N"]), set()).add(r["quantity"])
    out = [f"{q} rows" for q in ("fx", "fy") if any(q not in qs for qs in nodes.values())]
    if any(math.isnan(r[c]) for r in records for c in LAW_COLS):
        out.append("vertical law")
    return tuple(out)


def _fc_slopes(x, y, m):
    """Fritsch-Carlson limiting of Hermite slopes ``m`` so the interpolant stays monotone."""
    m = np.array(m, float)
    for k in range(len(x) - 1):
        delta = (y[k + 1] - y[k]) / (x[k + 1] - x[k])
        if delta <= 0.0:
            continue
        a, b = m[k] / delta, m[k + 1] / delta
        if a < 0.0:
            m[k], a = 0.0, 0.0
        if b < 0.0:
            m[k + 1], b = 0.0, 0.0
        s = a * a + b * b
        if s > 9.0:
            t = 3.0 / math.sqrt(s)
            m[k], m[k + 1] = t * a * delta, t * b * delta
    return m


def _pack(path, records):
    """Packed kernel rows (see :mod:`solver.mf.kernels`) of one source's records."""
    nodes = {}
    for r in records:
        nodes.setdefault((r["inflation_Pa"], r["load_N"]), {})[r["quantity"]] = r
    keys = sorted(nodes)
    rows = np.zeros((len(keys), K.NCOL))
    for i, (p, L) in enumerate(keys):
        qs = nodes[(p, L)]
        rows[i, K.C_P], rows[i, K.C_L] = p, L
        for q, off in (("fx", K.C_FX), ("fy", K.C_FY), ("mz", K.C_MZ)):
            if q in qs:
                rows[i, off:off + K.NQ] = [qs[q][c] for c in MF_COLS + W_COLS]
        rows[i, K.C_HASMZ] = 1.0 if "mz" in qs else 0.0
        r = qs["fx"]
        d = (L / r["a_total"]) ** (1.0 / r["n_total"])
        z = (L / r["a_soil"]) ** (1.0 / r["n_soil"])
        rows[i, K.C_LND], rows[i, K.C_MD] = math.log(d), r["n_total"]
        rows[i, K.C_LNZ], rows[i, K.C_MZS] = math.log(z), 1.0 / r["n_soil"]
        rows[i, K.C_LNL] = math.log(L)
    # per pressure level: monotone vertical law in load, limited slopes
    for p in sorted({k[0] for k in keys}):
        idx = np.flatnonzero(rows[:, K.C_P] == p)
        lnd, lnl, lnz = rows[idx, K.C_LND], rows[idx, K.C_LNL], rows[idx, K.C_LNZ]
        bad = np.flatnonzero(np.diff(lnd) <= 0.0)
        if bad.size:
            L0, L1 = rows[idx[bad[0]], K.C_L], rows[idx[bad[0] + 1], K.C_L]
            raise KimaFileError(f"{path}: inflation {p} Pa: vertical law gives a total penetration that "
                                f"does not increase from load {L0} N to {L1} N (columns a_total, n_total)")
        bad = np.flatnonzero(np.diff(lnz) <= 0.0)
        if bad.size:
            L0, L1 = rows[idx[bad[0]], K.C_L], rows[idx[bad[0] + 1], K.C_L]
            raise KimaFileError(f"{path}: inflation {p} Pa: soil law gives a sinkage that does not "
                                f"increase from load {L0} N to {L1} N (columns a_soil, n_soil)")
        rows[idx, K.C_MD] = _fc_slopes(lnd, lnl, rows[idx, K.C_MD])
        rows[idx, K.C_MZS] = _fc_slopes(lnl, lnz, rows[idx, K.C_MZS])
    return np.ascontiguousarray(rows)


@dataclass
class MFTable:
    """A Magic Formula table (all sources of a file) with one active source.

    Use :func:`load_table` to read one, :meth:`from_records` to build one,
    :meth:`select` to switch the source and :func:`write_table` to save it.

    Attributes
    ----------
    records : list of dict
        All rows of the file (every source), in the schema of :data:`COLUMNS`.
    source : str
        The active source (its rows are what :func:`solver.mf.evaluate` uses).
    rows : ndarray
        Packed kernel rows of the active source.
    path : str
        Where it came from (for messages).
    """

    records: list
    source: str
    rows: np.ndarray = field(repr=False)
    path: str = "<table>"
    comments: list = field(default_factory=list, repr=False)
    missing: tuple = ()

    @classmethod
    def from_records(cls, records, source=None, path="<table>", comments=(), partial=False):
        """Validate ``records`` and return a table with ``source`` active.

        ``source=None`` picks ``kima`` if present, else the first source in the records.
        ``partial`` admits nodes without fx or fy rows and without a vertical law (a fit of a
        campaign with a subset of the channels); such a table lists what it lacks in
        ``missing``, has no kernel rows and cannot be evaluated (MF mode needs all of it).
        """
        recs = []
        for i, r in enumerate(records):
            rec = dict(DEFAULTS)
            rec["note"] = ""
            rec.update(r)
            rec.setdefault("_line", i + 1)
            recs.append(rec)
        if not recs:
            raise KimaFileError(f"{path}: no rows")
        _validate(path, recs, partial)
        srcs = list(dict.fromkeys(r["source"] for r in recs))
        if source is None:
            source = "kima" if "kima" in srcs else srcs[0]
        if source not in srcs:
            raise KimaValueError("source", f"{path} has sources {srcs}, not {source!r}")
        active = [r for r in recs if r["source"] == source]
        missing = _missing(active)
        rows = np.zeros((0, K.NCOL)) if missing else _pack(path, active)
        return cls(records=recs, source=source, rows=rows, path=str(path), comments=list(comments),
                   missing=missing)

    def require_complete(self):
        """Raise :class:`~solver.errors.KimaModeError` if the table is partial (see ``missing``)."""
        if self.missing:
            from ..errors import KimaModeError

            raise KimaModeError(f"{self.path}: partial MF table (source {self.source}: no "
                                f"{', '.join(self.missing)}); it records fits but cannot be evaluated: "
                                f"MF mode needs fx and fy rows at every node and the vertical law")

    @property
    def sources(self):
        """Sources present in the file, in file order."""
        return list(dict.fromkeys(r["source"] for r in self.records))

    def select(self, source):
        """The same table with ``source`` active."""
        # the records were validated when this table was made (strictly unless it is partial)
        return MFTable.from_records(self.records, source=source, path=self.path, comments=self.comments,
                                    partial=True)

    @property
    def inflations(self):
        """Inflation pressures [Pa] of the active source (sorted)."""
        if self.missing:  # partial: no kernel rows, the records say
            return sorted({float(r["inflation_Pa"]) for r in self.active_records()})
        return sorted(set(self.rows[:, K.C_P].tolist()))

    def loads(self, inflation=None):
        """Node loads [N] of the active source at ``inflation`` (default: all, sorted)."""
        if self.missing:
            return sorted({float(r["load_N"]) for r in self.active_records()
                           if inflation is None or r["inflation_Pa"] == inflation})
        r = self.rows if inflation is None else self.rows[self.rows[:, K.C_P] == inflation]
        return sorted(set(r[:, K.C_L].tolist()))

    def active_records(self):
        """Records of the active source."""
        return [r for r in self.records if r["source"] == self.source]


def load_table(path, source=None, partial=False):
    """Read and validate an MF table CSV.

    Parameters
    ----------
    path : str or Path
        Table file (schema in ``docs/mf.md``).
    source : str, optional
        Source to activate (``kima``, ``fe``, ``measured``); default ``kima``
        if the file has it, else the file's first source.
    partial : bool
        Also read a partial table (nodes without fx or fy rows, blank vertical law), as
        ``kima mf fit --source csv`` writes for a campaign with a subset of the channels;
        its ``missing`` says what it lacks and it cannot be evaluated.

    Returns
    -------
    MFTable

    Raises
    ------
    KimaFileError
        Missing or malformed file; the message names the line and column.
    """
    path = Path(path)
    if not path.is_file():
        raise KimaFileError(f"{path}: file not found")
    try:
        text = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise KimaFileError(f"{path}: cannot read ({exc})") from None
    comments = [ln for ln in text if ln.lstrip().startswith("#")]
    records = _parse_rows(path, text, partial)
    return MFTable.from_records(records, source=source, path=str(path), comments=comments, partial=partial)


def _fmt(v):
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return repr(float(v))


def write_table(table_or_records, path, comments=()):
    """Write a table (or a list of records) as CSV with :data:`COLUMNS`.

    Parameters
    ----------
    table_or_records : MFTable or list of dict
        What to write (all sources).
    path : str or Path
        Output file.
    comments : sequence of str
        Comment lines written first (``# `` is prepended where missing).
    """
    recs = table_or_records.records if isinstance(table_or_records, MFTable) else table_or_records
    if isinstance(table_or_records, MFTable) and not comments:
        comments = table_or_records.comments
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        for c in comments:
            fh.write((c if c.startswith("#") else "# " + c) + "\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in recs:
            full = dict(DEFAULTS)
            full["note"] = ""
            full.update(r)
            w.writerow([_fmt(full[c]) for c in COLUMNS])
    return path
