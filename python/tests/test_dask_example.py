"""The Dask example (examples/dask_parquet.py) on a small Parquet dataset: each
partition's loads equal `linkgen.estimate` on that log alone."""

import importlib.util

import numpy as np
import pytest

import linkgen

from conftest import ROOT


def load_example():
    spec = importlib.util.spec_from_file_location("dask_parquet", ROOT / "python" / "examples" / "dask_parquet.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_dask_example_maps_estimate_over_the_partitions(tmp_path):
    pytest.importorskip("dask.distributed")
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    example = load_example()
    logs, out = tmp_path / "logs", tmp_path / "loads"
    example.make_demo(logs, logs=3, rows=1500)
    flags = {"sigma_length": 1e-4}
    counts = example.run(logs, out, flags, workers=1, threads=2)
    assert int(counts.to_numpy().sum()) == 3 * 1500
    result = pd.read_parquet(out)
    for path in sorted(logs.glob("*.parquet")):
        frame = pd.read_parquet(path)
        want = linkgen.estimate(frame, **flags)
        got = result[result["machine"] == frame["machine"].iloc[0]].sort_values("t")
        assert len(got) == len(frame)
        for name, values in want.items():
            if name == "status":
                assert list(got[name]) == list(values)
            else:
                g = got[name].to_numpy(dtype=np.float64)
                assert ((g.view(np.int64) == values.view(np.int64)) | (np.isnan(g) & np.isnan(values))).all(), name
