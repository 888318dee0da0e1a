"""`seaair simulate` as other FMI tools do it: the default experiment when no time is given, --start-time,
inputs over time from a CSV in fmpy's convention, and every --set checked against its variable."""
from __future__ import annotations

import csv
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import built_fmu

from seaair import cli


def read(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_start_time_moves_the_whole_experiment(tmp_path, capsys):
    out = tmp_path / "c.csv"
    assert cli.main(["simulate", str(built_fmu("testing/Counter3")), "--start-time", "5", "--stop-time", "6",
                     "--step-size", "0.25", "-o", str(out)]) == 0
    header, rows = read(out)
    assert [float(r[0]) for r in rows] == [5.0, 5.25, 5.5, 5.75, 6.0]
    assert header == ["time", "y", "steps"]
    assert [r[2] for r in rows] == ["0", "1", "2", "3", "4"]  # an Int32 output stays integral


def test_inputs_from_a_csv_follow_fmpys_convention(tmp_path):
    fmu = built_fmu("testing/Counter3")
    table = tmp_path / "in.csv"
    table.write_text("time,u,hold\n0,0,0\n1,2,0\n2,2,1\n3,-1,0\n")
    out = tmp_path / "c.csv"
    assert cli.main(["simulate", str(fmu), "--stop-time", "4", "--step-size", "0.125", "--input", str(table),
                     "-o", str(out)]) == 0
    _, rows = read(out)
    ours = np.array([[float(x) for x in r] for r in rows])
    signals = np.array([(0.0, 0.0, False), (1.0, 2.0, False), (2.0, 2.0, True), (3.0, -1.0, False)],
                       dtype=[("time", float), ("u", float), ("hold", bool)])
    ref = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=4.0, step_size=0.125, output_interval=0.125,
                            input=signals)
    np.testing.assert_array_equal(ours[:, 0], ref["time"])
    np.testing.assert_allclose(ours[:, 1], ref["y"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ours[:, 2], ref["steps"])


@pytest.mark.parametrize(("text", "fragment"), [
    ("u,hold\n0,0\n", "expected a header row starting with 'time'"),
    ("time,y\n0,1\n", "column y: Counter3.y is an output; only input variables can be set"),
    ("time,uu\n0,1\n", "has no variable 'uu' (did you mean 'u'?)"),
    ("time,hold\n0,0.5\n", "column Counter3.hold: a boolean input takes whole numbers"),
    ("time,u\n1,0\n0,1\n", "times must be finite and non-decreasing"),
    ("time,u\n0,abc\n", "a value is not a number"),
])
def test_a_bad_input_table_is_refused_naming_the_column(text, fragment, tmp_path, capsys):
    table = tmp_path / "in.csv"
    table.write_text(text)
    out = tmp_path / "c.csv"
    assert cli.main(["simulate", str(built_fmu("testing/Counter3")), "--input", str(table), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize(("setting", "fragment"), [
    ("y=1", "--set y: Counter3.y is an output; only parameter or input variables can be set"),
    ("hold=2", "--set hold: Counter3.hold is Boolean; expected true or false, got 2"),
    ("y0=abc", "--set y0: Counter3.y0 is Float64; expected a number, got 'abc'"),
    ("holdd=1", "--set holdd: Counter3.fmu has no variable 'holdd' (did you mean 'hold'?)"),
])
def test_every_set_is_checked_against_its_variable(setting, fragment, tmp_path, capsys):
    assert cli.main(["simulate", str(built_fmu("testing/Counter3")), "--set", setting, "-o",
                     str(tmp_path / "c.csv")]) == 2
    err = capsys.readouterr().err
    assert fragment in err, err
