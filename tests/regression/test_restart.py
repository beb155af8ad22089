"""Restart is bit-for-bit: N + N steps with a resume in between equal 2N uninterrupted steps,
also when the first part was stopped by Ctrl-C (SIGINT) in a separate process."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

from turbagg.cli import main


def _read(run_dir):
    with h5py.File(run_dir / "checkpoint.h5", "r") as f:
        ck = {k: f[k][...] for k in ("fluid/u_hat", "fluid/rhs_prev")}
        ck["step"] = int(f.attrs["step"])
    with h5py.File(run_dir / "run.h5", "r") as f:
        ts = {k: v[...] for k, v in f["timeseries"].items()}
        sp = {k: v[...] for k, v in f["spectra"].items()}
    return ck, ts, sp


def _assert_identical(a, b):
    ck_a, ts_a, sp_a = a
    ck_b, ts_b, sp_b = b
    assert ck_a["step"] == ck_b["step"]
    for k in ("fluid/u_hat", "fluid/rhs_prev"):
        assert np.array_equal(ck_a[k], ck_b[k]), k
    assert ts_a.keys() == ts_b.keys()
    for k in ts_a:
        assert np.array_equal(ts_a[k], ts_b[k]), k
    for k in sp_a:
        assert np.array_equal(sp_a[k], sp_b[k]), k


def test_resume_is_bit_for_bit(tiny_case, tmp_path):
    full, split = tmp_path / "full", tmp_path / "split"
    assert main(["run", str(tiny_case), "--out", str(full), "--quiet"]) == 0
    assert main(["run", str(tiny_case), "--out", str(split), "--quiet", "--set", "time.t_end=0.1"]) == 0
    assert main(["run", "--resume", str(split), "--quiet", "--set", "time.t_end=0.2"]) == 0
    a, b = _read(full), _read(split)
    assert a[0]["step"] == 20
    _assert_identical(a, b)


def test_sigint_then_resume_is_bit_for_bit(tiny_case, tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    # the interrupted run is set to t_end = 1000 (100,000 steps), so it is still stepping when the
    # interrupt comes on any machine; it is resumed to t = 10, where the straight run ends
    assert main(["run", str(tiny_case), "--out", str(full), "--quiet", "--set", "time.t_end=10.0"]) == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "turbagg.cli", "run", str(tiny_case), "--out", str(cut), "--quiet",
         "--set", "time.t_end=1000.0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ),
    )
    deadline = time.time() + 120
    # wait until the run is stepping (a few timeseries rows written), then interrupt it
    while time.time() < deadline:
        try:
            with h5py.File(cut / "run.h5", "r", locking=False) as f:
                if f["timeseries/t"].shape[0] >= 3:
                    break
        except (OSError, KeyError):
            pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    with h5py.File(cut / "checkpoint.h5", "r") as f:
        stopped_at = int(f.attrs["step"])
    assert 0 < stopped_at < 1000, "the interrupt should stop the run before its end"
    assert main(["run", "--resume", str(cut), "--quiet", "--set", "time.t_end=10.0"]) == 0
    _assert_identical(_read(full), _read(cut))
