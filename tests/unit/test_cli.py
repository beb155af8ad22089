"""Command-line behaviour: presets, show, and bad input that writes nothing."""
import json

import h5py
import numpy as np
import pytest

from turbagg.cli import main
from turbagg.config import list_cases


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_cases_lists_presets(capsys):
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for name, desc in list_cases():
        assert name in out and desc in out
    assert {"tgv", "hit64", "hit128"} <= {n for n, _ in list_cases()}


def test_show_prints_config_and_derived(capsys, tmp_path):
    js = tmp_path / "d.json"
    assert main(["show", "hit128", "--set", "fluid.n=64", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "n = 64" in out and "kmax_eta_estimate" in out
    d = json.loads(js.read_text())["fluid"]
    # stationary estimate eta = (nu^3/P)^(1/4), k_max = N/3 with the 2/3 rule
    assert d["kmax_eta_estimate"] == pytest.approx(64 / 3 * (1e-9 / 0.015) ** 0.25)
    # integer wavevectors with 0 < |k| < 5: count checked by brute force
    assert d["forced_modes"] == sum(1 for a in range(-5, 6) for b in range(-5, 6) for c in range(-5, 6)
                                    if 0 < a * a + b * b + c * c < 25)


@pytest.mark.parametrize("bad", [["--set", "fluid.nu=-1"], ["--set", "fluid.n=15"], ["--set", "fluid.dt=0"],
                                 ["--set", "fluid.typo=1"], ["--set", "fluid.n=abc"]])
def test_bad_input_writes_nothing_into_existing_run(tiny_case, tmp_path, bad, capsys):
    run = tmp_path / "run"
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "time.t_end=0.05"]) == 0
    before = _snapshot(run)
    capsys.readouterr()
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--overwrite"] + bad) == 2
    err = capsys.readouterr().err
    assert bad[1].split("=")[0] in err
    assert _snapshot(run) == before


def test_ctrl_c_before_the_loop_is_a_message_and_exit_130(tiny_case, tmp_path, capsys, monkeypatch):
    """Ctrl-C while a run is being set up (before its loop takes the signal) ends turbagg with
    status 130 and one line instead of a traceback, and leaves the run's files as they were."""
    from turbagg.run.simulation import Simulation

    run = tmp_path / "run"
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "time.t_end=0.05"]) == 0
    before = _snapshot(run)
    capsys.readouterr()

    def ctrl_c(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(Simulation, "run", ctrl_c)
    assert main(["run", "--resume", str(run), "--quiet", "--set", "time.t_end=0.1"]) == 130
    assert "turbagg: interrupted" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_existing_run_and_illegal_resume_change_are_refused(tiny_case, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "time.t_end=0.05"]) == 0
    before = _snapshot(run)
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["run", "--resume", str(run), "--quiet", "--set", "fluid.nu=0.5"]) == 2
    assert "fluid.nu" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_cfl_guard_stops_with_named_step_and_keeps_checkpoint(tiny_case, tmp_path, capsys):
    run = tmp_path / "run"
    # strong forcing makes the energy grow ~ P t until the CFL limit is crossed
    code = main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "fluid.cfl_max=0.3",
                 "--set", "forcing.power=20", "--set", "time.t_end=5.0", "--set", "output.checkpoint_interval=0.02",
                 "--set", "output.interval=0.01"])
    assert code == 3
    err = capsys.readouterr().err
    assert "CFL" in err and "fluid.cfl_max = 0.3" in err
    import re

    failed_step = int(re.search(r"at step (\d+)", err).group(1))
    with h5py.File(run / "checkpoint.h5", "r") as f:  # the last good checkpoint is intact
        ck_step = int(f.attrs["step"])
        u_hat = f["fluid/u_hat"][...]
    assert 0 < ck_step < failed_step
    assert np.isfinite(u_hat).all()


def test_provenance_and_summary(tiny_case, tmp_path):
    import tomllib

    run = tmp_path / "run"
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "output.average_from=0.1"]) == 0
    with h5py.File(run / "run.h5", "r") as f:
        cfg = tomllib.loads(f.attrs["config"])
        assert cfg["fluid"]["n"] == 16 and f.attrs["version"] and f.attrs["git_hash"]
        t = f["timeseries/t"][...]
        q = f["timeseries/q"][...]
        assert list(f["timeseries"])[0] == "t"
    s = json.loads((run / "summary.json").read_text())
    assert s["steps"] == 20 and s["finished"]
    assert s["final"]["q"] == q[-1]
    assert s["mean"]["q"] == pytest.approx(q[t >= 0.1 - 1e-12].mean(), rel=1e-14)
    assert s["average_samples"] == int((t >= 0.1 - 1e-12).sum())


def test_initial_field_from_another_runs_checkpoint(tiny_case, tmp_path):
    """fluid.init = checkpoint path: the new run starts from the old run's final field; on a
    finer grid (zero-padding) the energy is unchanged."""
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["run", str(tiny_case), "--out", str(first), "--quiet"]) == 0
    ck = first / "checkpoint.h5"
    assert main(["run", str(tiny_case), "--out", str(second), "--quiet", "--set", f"fluid.init='{ck}'",
                 "--set", "fluid.n=32", "--set", "time.t_end=0.01"]) == 0
    with h5py.File(first / "run.h5", "r") as f:
        q_end = f["timeseries/q"][-1]
    with h5py.File(second / "run.h5", "r") as f:
        q_start = f["timeseries/q"][0]
    assert q_start == pytest.approx(q_end, rel=1e-12)


def test_a_folder_named_like_a_preset_does_not_shadow_it(tmp_path, monkeypatch, capsys):
    """After `turbagg run hit128 --out hit128`, the name hit128 in that folder is still the preset
    (a folder is never a config file); a file of that name is read as the file, and it says so."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hit128").mkdir()
    (tmp_path / "hit128" / "run.h5").write_bytes(b"")
    assert main(["show", "hit128"]) == 0
    out = capsys.readouterr()
    assert "n = 128" in out.out and "both a preset" not in out.err
    (tmp_path / "tgv").write_text('[fluid]\nn = 16\ninit = "taylor-green"\n')
    assert main(["show", "tgv"]) == 0
    out = capsys.readouterr()
    assert "n = 16" in out.out and "'tgv' is both a preset and a file here; reading the file" in out.err


def test_show_into_a_closed_pipe_ends_quietly():
    """`turbagg show hit128 | head`: a reader that has gone gives no BrokenPipeError traceback,
    and the command exits with status 0 (here the pipe's read end is closed before anything is
    written, so every write fails)."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "turbagg.cli", "show", "hit128"], stdout=w,
                              stderr=subprocess.PIPE, text=True, check=False)
    finally:
        os.close(w)
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode == 0
