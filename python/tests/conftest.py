"""Shared fixtures: where the `linkgen` CLI is, for the tests that compare with it."""

import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]


def linkgen_cli() -> list[str]:
    """The CLI to compare with: $LINKGEN_BIN, else the workspace's own build."""
    env = os.environ.get("LINKGEN_BIN")
    if env:
        return [env]
    for profile in ("release", "debug"):
        exe = ROOT / "target" / profile / "linkgen"
        if exe.is_file():
            return [str(exe)]
    raise RuntimeError("no linkgen CLI: build it (cargo build) or set LINKGEN_BIN")
