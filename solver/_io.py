"""Reading the package's files: commented CSV tables (the seed's data) and TOML files."""

import csv
import math
import tomllib
from pathlib import Path

from .errors import KimaFileError

__all__ = ["DATA_DIR", "read_commented_csv", "read_toml", "csv_number"]

#: The package's data folder (seed tables, presets, default MF table).
DATA_DIR = Path(__file__).resolve().parent / "data"


def read_commented_csv(path):
    """Rows of a CSV file as dicts, skipping blank lines and ``#`` comment lines.

    Parameters
    ----------
    path : str or Path
        File; a bare name is looked up in :data:`DATA_DIR`.

    Returns
    -------
    list of dict
    """
    path = Path(path)
    if not path.is_absolute() and not path.is_file():
        path = DATA_DIR / path
    if not path.is_file():
        raise KimaFileError(f"{path}: file not found")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    except UnicodeDecodeError as exc:
        raise KimaFileError(f"{path}: not a text CSV file ({exc.reason} at byte {exc.start})") from None
    return list(csv.DictReader(lines))


def csv_number(text, where, default=None):
    """A finite float from a CSV cell; a bad cell is a :class:`KimaFileError` naming ``where``.

    Parameters
    ----------
    text : str or None
        The cell.
    where : str
        File, row and column, for the message (``"data.csv: data row 3, column 'load_N'"``).
    default : float, optional
        Value of an empty cell; None: an empty cell is an error.

    >>> csv_number(" 2.5 ", "x"), csv_number("", "x", 0.0)
    (2.5, 0.0)
    """
    s = (text or "").strip()
    if not s and default is not None:
        return default
    try:
        v = float(s)
    except ValueError:
        raise KimaFileError(f"{where}: not a number: {s!r}") from None
    if not math.isfinite(v):
        raise KimaFileError(f"{where}: not finite")
    return v


def read_toml(path, what="file"):
    """Parse a TOML file; a missing or invalid file is a :class:`KimaFileError` naming it.

    Parameters
    ----------
    path : str or Path
        File.
    what : str
        What the file is, for the message (``"scenario file"``, ...).

    Returns
    -------
    dict
    """
    path = Path(path)
    if not path.is_file():
        raise KimaFileError(f"{path}: {what} not found")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise KimaFileError(f"{path}: not valid TOML ({exc})") from None
