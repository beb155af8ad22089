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
