"""The array kernels (phi_k2, phi_d2) against the CLI, and their input rules.

The CLI reference: `linkgen estimate` on a log that carries exact derivative
columns evaluates the same generated Phi_d2 per row without any filter, and
writes shortest round-trip floats, so the two must agree bit for bit.
"""

import csv
import subprocess
import threading

import numpy as np
import pytest

import linkgen

from conftest import linkgen_cli


def states(n, seed=1):
    """`n` drive-space states inside the default loader's stroke box, with rates."""
    rng = np.random.default_rng(seed)
    return {
        "s_v": rng.uniform(-1.0, 1.0, n),
        "l_lift": rng.uniform(1.25, 1.97, n),
        "l_tilt": rng.uniform(1.82, 2.23, n),
        "s_v_dot": rng.uniform(-2.0, 2.0, n),
        "l_lift_dot": rng.uniform(-0.2, 0.2, n),
        "l_tilt_dot": rng.uniform(-0.2, 0.2, n),
        "s_v_ddot": rng.uniform(-1.5, 1.5, n),
        "l_lift_ddot": rng.uniform(-0.3, 0.3, n),
        "l_tilt_ddot": rng.uniform(-0.3, 0.3, n),
    }


def test_registry_lists_the_shipped_linkages():
    names = linkgen.linkages()
    assert "reverse_six_bar" in names and "tp_linkage" in names
    assert linkgen.default_linkage() in names
    lk = linkgen.Linkage("reverse_six_bar")
    assert "model_f" in lk.variants() and len(lk.spec_hash) == 64
    with pytest.raises(ValueError, match="unknown linkage `nope`; known: .*reverse_six_bar"):
        linkgen.Linkage("nope")
    with pytest.raises(ValueError, match="unknown variant `model_x`"):
        lk.variant("model_x")


def test_phi_d2_equals_the_cli_bit_for_bit(tmp_path):
    n = 400
    m = states(n)
    rng = np.random.default_rng(7)
    f_lift = rng.uniform(5e4, 3e5, n)
    f_tilt = rng.uniform(-2e5, 2e5, n)
    t = np.arange(n) * 0.01
    log = tmp_path / "log.csv"
    with open(log, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *linkgen.MOTION, "f_lift", "f_tilt"])
        for i in range(n):
            w.writerow([repr(float(t[i]))] + [repr(float(m[k][i])) for k in linkgen.MOTION] + [repr(float(f_lift[i])), repr(float(f_tilt[i]))])
    out = tmp_path / "loads.csv"
    phi_r = 4.0
    subprocess.run(
        [*linkgen_cli(), "estimate", "--input", str(log), "--output", str(out), "--variant", "model_f", "--phi-r", str(phi_r)],
        check=True,
        capture_output=True,
    )
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n
    py = linkgen.Linkage("reverse_six_bar").variant("model_f").phi_d2(**m, f_lift=f_lift, f_tilt=f_tilt, phi_r=phi_r, phi0=0.0)
    # The CLI also grades conditioning (kappa, docs/estimate.md); its flagged rows
    # still carry values, from the same Phi_d2 the kernel evaluates.
    for i, r in enumerate(rows):
        assert (r["status"] if r["status"] != "ill_conditioned" else "ok") == py["status"][i]
        if py["status"][i] == "ok":
            for k in ("f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3"):
                assert float(r[k]) == py[k][i], (i, k)
    assert sum(r["status"] == "ok" for r in rows) > n // 2


def test_a_sample_that_cannot_be_evaluated_has_a_status_not_a_bare_nan():
    m = states(4)
    m["l_lift"][1] = 0.2  # far below any assembly
    m["l_tilt"][2] = np.nan
    out = linkgen.Linkage("reverse_six_bar").variant("model_f").phi_d2(**m, f_lift=np.full(4, 1e5), f_tilt=np.zeros(4), phi_r=4.0)
    assert out["status"][0] == "ok" and out["status"][3] == "ok"
    assert out["status"][1].startswith("no_assembly:")
    assert out["status"][2] == "bad_input:non_finite"
    ok = out["status"] == "ok"
    for k in ("f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3"):
        assert np.all(np.isfinite(out[k][ok])) and np.all(np.isnan(out[k][~ok]))


def test_phi_k2_round_trips_through_the_joint_angles():
    m = states(50)
    j = linkgen.Linkage("reverse_six_bar").phi_k2(**m)
    assert np.all(j["status"] == "ok")
    np.testing.assert_array_equal(j["s_v"], m["s_v"])
    # theta2 grows with the lift cylinder's length (the boom rises as it extends).
    order = np.argsort(m["l_lift"])
    assert np.all(np.diff(j["theta2"][order]) > 0)


def test_shape_dtype_and_length_rules():
    v = linkgen.Linkage("reverse_six_bar").variant("model_f")
    m = states(3)
    base = dict(f_lift=np.ones(3), f_tilt=np.ones(3), phi_r=4.0)
    with pytest.raises(ValueError, match="`l_tilt` has 2 samples, but `s_v` has 3"):
        v.phi_d2(**dict(m, l_tilt=np.ones(2)), **base)
    with pytest.raises(ValueError, match="`s_v`: expected a 1-D array, got shape \\(3, 1\\)"):
        v.phi_d2(**dict(m, s_v=np.ones((3, 1))), **base)
    with pytest.raises(ValueError, match="`l_lift`: expected real numbers"):
        v.phi_d2(**dict(m, l_lift=np.array(["a", "b", "c"])), **base)
    with pytest.raises(ValueError, match="missing argument\\(s\\): l_tilt_ddot"):
        v.phi_d2(**{k: x for k, x in m.items() if k != "l_tilt_ddot"}, **base)
    with pytest.raises(ValueError, match="unknown argument\\(s\\): l_lfit"):
        v.phi_d2(**m, l_lfit=np.ones(3), **base)
    # Other real dtypes are converted; a float64 array is used as it is.
    a = v.phi_d2(**{k: x.astype(np.float32).astype(np.float64) for k, x in m.items()}, **base)
    b = v.phi_d2(**{k: x.astype(np.float32) for k, x in m.items()}, **base)
    np.testing.assert_array_equal(a["f_vehicle"], b["f_vehicle"])
    # A strided view is accepted (copied once into a contiguous array).
    big = states(6)
    c = v.phi_d2(**{k: x[::2] for k, x in big.items()}, **base)
    d = v.phi_d2(**{k: np.ascontiguousarray(x[::2]) for k, x in big.items()}, **base)
    np.testing.assert_array_equal(c["m_buck3"], d["m_buck3"])


def test_the_gil_is_released_during_the_loop():
    n = 600_000
    m = states(n, seed=3)
    v = linkgen.Linkage("reverse_six_bar").variant("model_f")
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    names = linkgen.MOTION + ("f_lift", "f_tilt", "phi_r", "phi0")
    cols = [m[k] for k in linkgen.MOTION] + [np.full(n, 1e5), np.zeros(n), np.full(n, 4.0), np.zeros(n)]
    assert len(cols) == len(names)
    th = threading.Thread(target=spin)
    th.start()
    try:
        # The compiled call alone: no Python bytecode runs in this thread between the reads.
        before = count[0]
        v._core.phi_d2(cols)
        during = count[0] - before
    finally:
        stop.set()
        th.join()
    # With the GIL held for the whole call the spinning thread could not run at all.
    assert during > 1000, during
