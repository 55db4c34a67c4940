"""`linkgen.estimate` against the CLI's `linkgen estimate` on the same log.

The CLI writes shortest round-trip decimals, and Python's `float` parses them
back to the very same double, so every value must agree bit for bit; an empty
CLI cell is NaN here. Bad input must raise ValueError with the CLI's message.
The Parquet files are written by pyarrow, so they also check that the CLI reads
and writes Parquet that other tools make and read.
"""

import csv
import math
import subprocess

import numpy as np
import pytest

import linkgen

from conftest import linkgen_cli

COLUMNS = ["t", "s_v", "l_lift", "l_tilt", "p_lift_head", "p_lift_rod", "p_tilt_head", "p_tilt_rod"]


def log(n, out_of_stroke=40):
    """A motion inside the default loader's strokes at 100 Hz, with pressures (Pa).
    Row `out_of_stroke` jumps out of the lift stroke for one sample: a spike, which
    the CLI marks `bad_input:spike_l_lift` and leaves out of every fit."""
    t = np.arange(n) * 0.01
    cols = {
        "t": t,
        "s_v": 0.3 * np.sin(0.7 * t),
        "l_lift": 1.6 + 0.25 * np.sin(1.1 * t),
        "l_tilt": 2.0 + 0.15 * np.sin(1.7 * t),
        "p_lift_head": 100e5 + 20e5 * np.sin(t),
        "p_lift_rod": np.full(n, 10e5),
        "p_tilt_head": np.full(n, 50e5),
        "p_tilt_rod": 20e5 + 5e5 * np.cos(t),
    }
    if out_of_stroke is not None and out_of_stroke < n:
        cols["l_lift"][out_of_stroke] = 2.5
    return cols


def write_csv(path, cols):
    names = list(cols)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*(cols[k] for k in names)):
            w.writerow([repr(float(x)) for x in row])


def read_csv_floats(path):
    """Columns of a CSV read with Python's correctly rounded `float`."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    return {h: [r[j] for r in body] for j, h in enumerate(head)}


def cli(*args):
    return subprocess.run(linkgen_cli() + list(args), capture_output=True, text=True)


def assert_same_as_cli(out, cli_cols):
    assert list(out) == list(cli_cols), "same columns, same order"
    for name, cells in cli_cols.items():
        got = out[name]
        assert len(got) == len(cells)
        if name == "status":
            assert list(got) == cells
            continue
        want = np.array([math.nan if c == "" else float(c) for c in cells])
        same = (want.view(np.int64) == np.asarray(got, dtype=np.float64).view(np.int64)) | (
            np.isnan(want) & np.isnan(got)
        )
        assert same.all(), f"{name}: first difference at row {np.argmin(same) + 1}"


@pytest.mark.parametrize(
    "flags",
    [[], ["--sigma-length", "1e-4", "--sigma-pressure", "5e4"], ["--window", "31", "--variant", "model_n"]],
)
def test_estimate_equals_the_cli_bit_for_bit(tmp_path, flags):
    cols = log(1500)
    path = tmp_path / "log.csv"
    write_csv(path, cols)
    r = cli("estimate", "--input", str(path), "--output", str(tmp_path / "out.csv"), *flags)
    assert r.returncode == 0, r.stderr
    expected = read_csv_floats(tmp_path / "out.csv")
    parsed = {k: np.array([float(x) for x in v]) for k, v in read_csv_floats(path).items()}
    kwargs = {}
    for k, v in zip(flags[::2], flags[1::2]):
        kwargs[k[2:].replace("-", "_")] = v
    out = linkgen.estimate(parsed, **kwargs)
    assert_same_as_cli(out, expected)
    assert out["status"][40] == "bad_input:spike_l_lift"


def test_estimate_takes_a_pandas_frame_and_keyword_values(tmp_path):
    pd = pytest.importorskip("pandas")
    cols = log(800)
    path = tmp_path / "log.csv"
    write_csv(path, cols)
    r = cli("estimate", "--input", str(path), "--output", str(tmp_path / "out.csv"), "--sigma-length", "0.0001")
    assert r.returncode == 0, r.stderr
    frame = pd.DataFrame({k: [float(x) for x in v] for k, v in read_csv_floats(path).items()})
    frame["note"] = "an extra text column is ignored"
    out = linkgen.estimate(frame, sigma_length=1e-4)
    assert_same_as_cli(out, read_csv_floats(tmp_path / "out.csv"))
    assert out["f_buck_y0"].dtype == np.float64 and out["status"].dtype.kind == "U"
    # An ok row is never NaN, a row without an estimate always is.
    ok = out["status"] == "ok"
    assert np.isfinite(out["f_buck_y0"][ok]).all()
    spike = out["status"] == "bad_input:spike_l_lift"
    assert spike.sum() == 1 and np.isnan(out["f_buck_y0"][spike]).all()


def test_parquet_both_ways_through_the_cli_equals_estimate(tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    cols = log(1200)
    src = tmp_path / "log.parquet"
    pq.write_table(pa.table(cols), src, row_group_size=500)  # snappy, pyarrow's default
    out_path = tmp_path / "loads.parquet"
    r = cli("estimate", "--input", str(src), "--output", str(out_path), "--sd")
    assert r.returncode == 0, r.stderr
    table = pq.read_table(out_path)
    out = linkgen.estimate(pq.read_table(src).to_pandas(), sd=True)
    assert table.column_names == list(out)
    for name in table.column_names:
        got = table.column(name).to_numpy(zero_copy_only=False)
        if name == "status":
            assert list(got) == list(out[name])
        else:
            # Parquet nulls are NaN here; the doubles are the same bits.
            got = np.asarray([math.nan if x is None else x for x in table.column(name).to_pylist()])
            both_nan = np.isnan(got) & np.isnan(out[name])
            assert ((got.view(np.int64) == out[name].view(np.int64)) | both_nan).all(), name


def cli_error(tmp_path, cols, *flags):
    path = tmp_path / "bad.csv"
    write_csv(path, cols)
    r = cli("estimate", "--input", str(path), "--output", str(tmp_path / "o.csv"), *flags)
    assert r.returncode in (1, 2)
    return path, r.stderr.splitlines()[0].removeprefix("error: ")


def test_bad_input_raises_the_clis_message(tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    cols = log(100)
    cols["l_lift"][4] = np.nan
    path = tmp_path / "bad.parquet"
    pq.write_table(pa.table(cols), path)
    r = cli("estimate", "--input", str(path), "--output", str(tmp_path / "o.csv"))
    assert r.returncode == 1
    message = r.stderr.splitlines()[0].removeprefix("error: ")
    assert "row 5, column `l_lift`: `NaN` is not a finite number" in message
    with pytest.raises(ValueError) as e:
        linkgen.estimate(cols, label=str(path))
    assert str(e.value) == message
    # A missing column: the CLI's list of what is missing and present.
    short = {k: v for k, v in log(100).items() if k != "l_tilt"}
    path, message = cli_error(tmp_path, short)
    with pytest.raises(ValueError) as e:
        linkgen.estimate(short, label=str(path))
    assert str(e.value) == message and "missing column(s): l_tilt" in message
    # A bad flag value: the CLI's own parser and message.
    path, message = cli_error(tmp_path, log(100), "--sigma-length", "-1.0")
    with pytest.raises(ValueError) as e:
        linkgen.estimate(log(100), sigma_length=-1.0)
    assert str(e.value) == message and "is not a finite 1σ >= 0" in message
    with pytest.raises(ValueError, match="unexpected argument '--sigma-lenght'"):
        linkgen.estimate(log(100), sigma_lenght=1e-4)
    # Time going backwards.
    back = log(100)
    back["t"][9] = back["t"][8]
    path = tmp_path / "back.parquet"
    pq.write_table(pa.table(back), path)
    r = cli("estimate", "--input", str(path), "--output", str(tmp_path / "o.csv"))
    message = r.stderr.splitlines()[0].removeprefix("error: ")
    with pytest.raises(ValueError) as e:
        linkgen.estimate(back, label=str(path))
    assert str(e.value) == message and "row 10: time goes backwards" in message


def test_column_types_and_shapes(tmp_path):
    cols = log(100)
    cols["l_lift"] = np.array(["1.6"] * 100)
    with pytest.raises(ValueError, match="column `l_lift` holds dtype <U3, not numbers"):
        linkgen.estimate(cols)
    cols = log(100)
    cols["s_v"] = cols["s_v"][:50]
    with pytest.raises(ValueError, match="column `s_v` has 50 rows"):
        linkgen.estimate(cols)
    cols = log(100)
    cols["t"] = cols["t"].reshape(10, 10)
    with pytest.raises(ValueError, match="expected a 1-D column"):
        linkgen.estimate(cols)
    # Integer and float32 columns are read as their values.
    cols = log(300, out_of_stroke=None)
    ref = linkgen.estimate(cols)
    cols["p_lift_rod"] = cols["p_lift_rod"].astype(np.int64)
    assert (linkgen.estimate(cols)["f_buck_y0"] == ref["f_buck_y0"]).all()
    with pytest.raises(ValueError, match="expected a DataFrame or a dict"):
        linkgen.estimate([1, 2, 3])
