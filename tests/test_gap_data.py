"""Campaign file validation of solver.gap (docs/design.md §8 columns)."""

import hashlib

import numpy as np
import pytest

from solver.errors import KimaFileError
from solver.gap.data import combine, load_campaign

GOOD = """# a comment line
load_N,slip,slip_angle_deg,speed_mps,pass,group,Fx_N,sinkage_m
20000,0.1,0,1.0,1,a,3000,0.05
20000,0.2,0,1.0,2,a,4000,0.06
30000,0.1,0,2.0,1,b,4500,0.07
"""


def _write(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reads_good_file_and_never_modifies_it(tmp_path):
    p = _write(tmp_path, GOOD)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    c = load_campaign(p)
    assert hashlib.sha256(p.read_bytes()).hexdigest() == digest
    assert c.n == 3
    assert c.channels == ["Fx_N", "sinkage_m"]
    np.testing.assert_array_equal(c.ops["pass"], [1, 2, 1])
    assert list(c.group) == ["a", "a", "b"]
    assert np.isnan(c.ops["inflation_kPa"]).all()          # not given
    assert c.given == {"speed_mps", "pass", "group"}


@pytest.mark.parametrize("col", ["load_N", "slip", "slip_angle_deg"])
def test_missing_required_column_is_named(tmp_path, col):
    lines = GOOD.splitlines()
    header = lines[1].split(",")
    j = header.index(col)
    text = "\n".join(",".join(c for k, c in enumerate(l.split(",")) if k != j) if not l.startswith("#") else l
                     for l in lines)
    with pytest.raises(KimaFileError, match=f"missing required column '{col}'"):
        load_campaign(_write(tmp_path, text))


def test_non_numeric_cell_names_row_and_column(tmp_path):
    text = GOOD.replace("20000,0.2,0,1.0,2,a,4000", "20000,0.2,0,1.0,2,a,abc")
    with pytest.raises(KimaFileError, match=r"data row 2 \(line 4\), column 'Fx_N': non-numeric value 'abc'"):
        load_campaign(_write(tmp_path, text))


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", ""])
def test_nan_inf_empty_cell_is_an_error(tmp_path, bad):
    text = GOOD.replace("30000,0.1,0,2.0,1,b,4500,0.07", f"30000,0.1,0,2.0,1,b,4500,{bad}")
    with pytest.raises(KimaFileError, match=r"data row 3 \(line 5\), column 'sinkage_m'"):
        load_campaign(_write(tmp_path, text))


@pytest.mark.parametrize("old,new,col", [("30000,0.1", "-5,0.1", "load_N"), ("20000,0.1,0", "20000,1.5,0", "slip"),
                                          ("1.0,2,a", "1.0,2.5,a", "pass"), ("20000,0.2,0,", "20000,0.2,95,",
                                                                               "slip_angle_deg")])
def test_out_of_range_value_is_an_error(tmp_path, old, new, col):
    text = GOOD.replace(old, new, 1)
    with pytest.raises(KimaFileError, match=f"column '{col}'"):
        load_campaign(_write(tmp_path, text))


def test_no_channel_ragged_row_and_missing_file(tmp_path):
    with pytest.raises(KimaFileError, match="no measured channel"):
        load_campaign(_write(tmp_path, "load_N,slip,slip_angle_deg\n1000,0,0\n"))
    with pytest.raises(KimaFileError, match="data row 1 .* has 3 cells"):
        load_campaign(_write(tmp_path, "load_N,slip,slip_angle_deg,Fx_N\n1000,0,0\n", "r.csv"))
    with pytest.raises(KimaFileError, match="file not found"):
        load_campaign(tmp_path / "nope.csv")
    with pytest.raises(KimaFileError, match="time_s"):
        load_campaign(_write(tmp_path, "time_s,load_N,slip,slip_angle_deg,Fx_N\n0,1000,0,0,1\n", "t.csv"))


def test_combine_marks_unmeasured_channels(tmp_path):
    a = load_campaign(_write(tmp_path, "load_N,slip,slip_angle_deg,Fx_N\n1000,0.1,0,5\n1000,0.2,0,6\n", "a.csv"))
    b = load_campaign(_write(tmp_path, "load_N,slip,slip_angle_deg,Fy_N\n1000,0,5,-7\n", "b.csv"))
    c = combine([a, b])
    assert c.n == 3 and c.channels == ["Fx_N", "Fy_N"]
    np.testing.assert_array_equal(c.mask("Fx_N"), [True, True, False])
    np.testing.assert_array_equal(c.mask("Fy_N"), [False, False, True])
    assert list(c.group) == ["a", "a", "b"]                 # one group per file
