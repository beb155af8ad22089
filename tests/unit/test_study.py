"""A study runs its entries, analyses the particle runs, draws the figures, and on a second
call keeps what is finished."""
import json

from turbagg.run.study import StudyRun, run_study


def test_study_runs_analyses_plots_and_resumes(tmp_path, tiny_case, capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_cli_coupled import TINY_COUPLED

    coupled = tmp_path / "coupled.toml"
    coupled.write_text(TINY_COUPLED)
    study = (
        StudyRun("spinup", str(tiny_case)),
        StudyRun("two-way", str(coupled), ("fluid.init='{out}/spinup/checkpoint.h5'",)),
    )
    out = tmp_path / "study"
    res = run_study(study, out, progress=False)
    assert not res["interrupted"]
    assert (out / "two-way" / "analysis.h5").is_file() and not (out / "spinup" / "analysis.h5").exists()
    assert res["written"] and all(p.is_file() for p in res["written"])
    # the coupled run started from the spin-up's final field
    import h5py

    with h5py.File(out / "spinup" / "run.h5") as a, h5py.File(out / "two-way" / "run.h5") as b:
        assert b["timeseries/q"][0] == a["timeseries/q"][-1]
    before = (out / "two-way" / "summary.json").read_text()
    capsys.readouterr()
    run_study(study, out, progress=False)
    assert "finished earlier, kept" in capsys.readouterr().err
    assert (out / "two-way" / "summary.json").read_text() == before
    assert json.loads(before)["finished"]


def _two_step_study(tmp_path, tiny_case):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_cli_coupled import TINY_COUPLED

    coupled = tmp_path / "coupled.toml"
    coupled.write_text(TINY_COUPLED)
    return (
        StudyRun("spinup", str(tiny_case)),
        StudyRun("two-way", str(coupled), ("fluid.init='{out}/spinup/checkpoint.h5'",)),
    )


def test_realisations_are_planned_with_their_own_spinup_seed(tmp_path, tiny_case):
    """Realisation i: spin-up seed S + i on the entry that starts from nothing, the case from its
    own realisation's spin-up; the presets' own seed in the study folder itself."""
    from turbagg.config import load_config
    from turbagg.run.study import _plan, own_seed

    study = _two_step_study(tmp_path, tiny_case)
    own = own_seed(study)
    assert own == load_config(str(tiny_case)).fluid.seed
    plan = _plan(study, tmp_path / "s", 3, None)
    assert [p.dir.relative_to(tmp_path / "s").as_posix() for p in plan] == [
        "spinup", "two-way", f"seed-{own + 1}/spinup", f"seed-{own + 1}/two-way", f"seed-{own + 2}/spinup",
        f"seed-{own + 2}/two-way"]
    assert plan[0].overrides == () and plan[2].overrides == (f"fluid.seed={own + 1}",)
    assert plan[3].overrides == (f"fluid.init='{tmp_path / 's' / f'seed-{own + 1}'}/spinup/checkpoint.h5'",)
    assert plan[3].after == (tmp_path / "s" / f"seed-{own + 1}" / "spinup",)
    assert [p.dir.parent.name for p in _plan(study, tmp_path / "s", 1, own + 5)] == [f"seed-{own + 5}"] * 2


def test_realisations_side_by_side_then_ensemble_figures(tmp_path, tiny_case, capsys):
    """Two realisations, two runs at a time in their own processes: each case starts from its own
    spin-up, the spin-ups differ, and the figures draw the two-way case as the mean of 2 with a
    band whose half-width is the standard error of the two runs."""
    import csv

    import h5py
    import numpy as np
    import pytest

    from turbagg.run.study import find_realisations, own_seed

    study = _two_step_study(tmp_path, tiny_case)
    out = tmp_path / "study"
    res = run_study(study, out, progress=False, realisations=2, jobs=2)
    assert not res["interrupted"]
    roots = find_realisations(out)
    assert roots == [out, out / f"seed-{own_seed(study) + 1}"]
    q = []
    for root in roots:  # to round-off: each process plans its own FFTs
        with h5py.File(root / "spinup" / "run.h5") as a, h5py.File(root / "two-way" / "run.h5") as b:
            assert b["timeseries/q"][0] == pytest.approx(a["timeseries/q"][-1], rel=1e-13)
            q.append(b["timeseries/q"][()])
    assert q[0][0] != q[1][0]
    rows = [r for r in csv.DictReader(open(out / "figures" / "fig01.csv")) if r["panel"] == "a"]
    assert len({r["run"] for r in rows}) == 1 and rows[0]["run"].endswith("(two-way), mean of 2")
    mean = np.array([float(r["y"]) for r in rows if r["series"] == "q"])
    se = np.array([float(r["y"]) for r in rows if r["series"] == "q_se"])
    np.testing.assert_allclose(mean, (q[0] + q[1]) / 2, rtol=1e-12)
    np.testing.assert_allclose(se, np.abs(q[0] - q[1]) / 2, rtol=1e-9)  # s/√2 with s = |a − b|/√2
    capsys.readouterr()
    run_study(study, out, progress=False, realisations=2, jobs=2)
    assert capsys.readouterr().err.count("finished earlier, kept") == 4


def test_a_run_with_only_the_previous_checkpoint_is_resumed_not_overwritten(tmp_path):
    """A crash between the two renames of a checkpoint write leaves checkpoint.prev.h5 alone;
    the study must resume from it (``turbagg run --resume`` falls back to it), not start over."""
    from turbagg.run.study import _command, _Planned, _resumable

    d = tmp_path / "run"
    d.mkdir()
    (d / "config.toml").write_text("")
    planned = _Planned(d, StudyRun("run", "tiny"), (), ())
    assert not _resumable(d) and "--overwrite" in _command(planned)
    (d / "checkpoint.prev.h5").write_bytes(b"")
    assert _resumable(d) and _command(planned)[-2:] == ["--resume", str(d)]


def test_a_terminated_side_by_side_study_stops_its_runs_with_checkpoints(tmp_path, tiny_case):
    """SIGTERM to a study running two runs side by side: each run gets SIGINT, writes its
    checkpoint and ends before the study does (no run outlives it to meet a second writer when
    the study is started again)."""
    import signal
    import subprocess
    import sys
    import time

    long = tmp_path / "long.toml"
    long.write_text(tiny_case.read_text().replace("t_end = 0.2", "t_end = 50.0"))
    out = tmp_path / "study"
    script = (f"from turbagg.run.study import StudyRun, run_study\n"
              f"run_study((StudyRun('a', {str(long)!r}), StudyRun('b', {str(long)!r}, ('fluid.seed=9',))), "
              f"{str(out)!r}, progress=False, jobs=2)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    # checkpoint.prev.h5 appears with a run's second checkpoint: both are in their time loops
    while time.time() < deadline and not all((out / n / "checkpoint.prev.h5").is_file() for n in "ab"):
        time.sleep(0.2)
    parent.send_signal(signal.SIGTERM)
    parent.wait(timeout=120)
    alive = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
    assert alive == [], f"runs outlived the study: {alive}"
    import json

    for n in "ab":
        summary = json.loads((out / n / "summary.json").read_text())
        assert summary["interrupted"] and not summary["finished"] and summary["t"] < 50.0


def test_kept_results_outlive_the_study_folder(tmp_path, tiny_case, capsys):
    """``keep``: each finished run's small results go to the kept folder (run.h5 without
    snapshots, analysis.h5, summary and config; a spin-up's final field); with the study folder
    lost, the next call restores them instead of running them again, the comparisons read the
    restored runs as they read the originals, and a new run starts from the kept spin-up with
    the same bits as from the original."""
    import shutil
    import sys
    from pathlib import Path

    import h5py
    import numpy as np

    sys.path.insert(0, str(Path(__file__).parents[2] / "examples"))
    from reproduction_table import claims

    from turbagg.io.checkpoint import read_checkpoint

    study = _two_step_study(tmp_path, tiny_case)
    out, kept = tmp_path / "study", tmp_path / "kept"
    assert not run_study(study, out, progress=False, keep=kept)["interrupted"]
    assert sorted(p.name for p in (kept / "two-way").iterdir()) == ["analysis.h5", "config.toml", "run.h5",
                                                                     "summary.json"]
    with h5py.File(kept / "two-way" / "run.h5") as k, h5py.File(out / "two-way" / "run.h5") as o:
        assert "snapshots" in o and "snapshots" not in k and k.attrs["kept"] == "without snapshots"
        np.testing.assert_array_equal(k["timeseries/q"][()], o["timeseries/q"][()])
    final = read_checkpoint(out / "spinup" / "checkpoint.h5")[0]
    with h5py.File(kept / "spinup" / "checkpoint.h5") as f:
        for name in ("fluid/u_hat", "fft/wisdom0"):  # the field and the FFT plans the cases import
            np.testing.assert_array_equal(f[name][()], final[name])
    original = claims(out / "two-way")

    shutil.rmtree(out)
    later = study + (StudyRun("two-way-b", study[1].case, study[1].overrides),)
    capsys.readouterr()
    assert not run_study(later, out, progress=False, keep=kept)["interrupted"]
    err = capsys.readouterr().err
    assert err.count("restored from the kept results") == 2 and err.count("finished earlier, kept") == 2
    assert json.dumps(claims(out / "two-way"), sort_keys=True) == json.dumps(original, sort_keys=True)  # NaN too
    with h5py.File(out / "two-way" / "run.h5") as a, h5py.File(out / "two-way-b" / "run.h5") as b:
        np.testing.assert_array_equal(b["timeseries/q"][()], a["timeseries/q"][()])  # the same start: same run
    assert (kept / "two-way-b" / "analysis.h5").is_file()
    import pytest

    from turbagg.config import ConfigError
    from turbagg.run.simulation import Simulation

    with pytest.raises(ConfigError, match="kept final field of a finished run"):
        Simulation.resume(out / "spinup", [("time.t_end", 1.0)])
