"""Loads from a fleet's Parquet logs with Dask: `linkgen.estimate` per partition.

A telematics store keeps one Parquet file per machine and shift; Dask reads
the folder as one partition per file, and `map_partitions` runs the CLI's
whole `estimate` (filter, conditioning, 1 sigma, statuses) on each log. The
estimate runs in Rust with the GIL released, so the threads of one worker run
in parallel.

    python dask_parquet.py LOGS_DIR OUT_DIR [--workers 1] [--threads 2] [flags]
    python dask_parquet.py --demo DEMO_DIR OUT_DIR     # makes a small dataset first

Each partition must be one whole log (a machine's time series): the filter
fits windows of neighbouring rows, so a log split across partitions would get
one-sided windows at the split. `--sigma-length` and the other CLI flags are
passed on (`--sigma-length 1e-4` becomes `sigma_length=1e-4`).
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np
import pandas as pd

import linkgen


def estimate_partition(frame: pd.DataFrame, flags: dict) -> pd.DataFrame:
    """The loads of one log (one partition), with its `machine` column kept."""
    if len(frame) == 0:
        return empty_result(flags)
    out = pd.DataFrame(linkgen.estimate(frame, **flags))
    out["status"] = out["status"].astype("string")
    machine = frame["machine"] if "machine" in frame.columns else pd.Series([""] * len(frame))
    out.insert(0, "machine", machine.astype("string").to_numpy())
    return out


def empty_result(flags: dict) -> pd.DataFrame:
    """The result's columns and types (Dask's `meta`)."""
    names = ["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status"]
    if any(k.startswith("sigma_") for k in flags) or flags.get("sd"):
        names += ["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3"]
    names.append("cond")
    frame = pd.DataFrame({n: pd.Series(dtype="string" if n == "status" else np.float64) for n in names})
    frame.insert(0, "machine", pd.Series(dtype="string"))
    return frame


def make_demo(folder: pathlib.Path, logs: int = 3, rows: int = 2000) -> None:
    """`logs` Parquet files of `rows` rows at 100 Hz: a motion inside the default
    loader's strokes with chamber pressures (Pa), one machine per file."""
    folder.mkdir(parents=True, exist_ok=True)
    for m in range(logs):
        t = np.arange(rows) * 0.01
        w = 1.0 + 0.1 * m
        pd.DataFrame(
            {
                "machine": f"loader-{m}",
                "t": t,
                "s_v": 0.3 * np.sin(0.7 * w * t),
                "l_lift": 1.6 + 0.25 * np.sin(1.1 * w * t),
                "l_tilt": 2.0 + 0.15 * np.sin(1.7 * w * t),
                "p_lift_head": 100e5 + 20e5 * np.sin(w * t),
                "p_lift_rod": 10e5,
                "p_tilt_head": 50e5,
                "p_tilt_rod": 20e5 + 5e5 * np.cos(t),
            }
        ).to_parquet(folder / f"loader-{m}.parquet", index=False)


def run(logs: pathlib.Path, out: pathlib.Path, flags: dict, workers: int = 1, threads: int = 2) -> pd.DataFrame:
    """Estimates every log in `logs` on a local cluster, writes `out` (Parquet)
    and returns the status counts per machine."""
    import dask.dataframe as dd
    from dask.distributed import Client, LocalCluster

    # processes=False: the workers are threads of this process (the estimate
    # releases the GIL), which fits a small machine and starts fast; the comms are
    # in-process, and no dashboard is started.
    with LocalCluster(
        n_workers=workers,
        threads_per_worker=threads,
        processes=False,
        dashboard_address=None,
        worker_dashboard_address=None,
    ) as cluster:
        with Client(cluster):
            frame = dd.read_parquet(str(logs), split_row_groups=False)
            loads = frame.map_partitions(estimate_partition, flags, meta=empty_result(flags))
            loads.to_parquet(str(out), write_index=False)
            counts = loads.groupby(["machine", "status"]).size().compute()
    return counts.unstack(fill_value=0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", type=pathlib.Path)
    p.add_argument("out", type=pathlib.Path)
    p.add_argument("--demo", action="store_true", help="first write a small demo dataset into LOGS")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    args, rest = p.parse_known_args()
    flags = {}
    for key, value in zip(rest[::2], rest[1::2]):
        flags[key.lstrip("-").replace("-", "_")] = value
    if args.demo:
        make_demo(args.logs)
    print(run(args.logs, args.out, flags, args.workers, args.threads).to_string())


if __name__ == "__main__":
    main()
