"""The Python API: build a run from a case with overrides, call a diagnostic on a schedule, run
to a time or for a number of steps, and continue in the same files."""
import h5py
import numpy as np
import pytest

import turbagg
from turbagg.config import ConfigError


def test_from_case_overrides_and_default_folder(tiny_case, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = turbagg.Simulation.from_case(tiny_case, set={"time.t_end": 0.05, "fluid.seed": 4}, progress=False)
    assert sim.cfg.time.t_end == 0.05 and sim.cfg.fluid.seed == 4
    assert sim.out.resolve() == tmp_path / "runs" / "tiny" and not sim.out.exists()  # nothing written yet
    with pytest.raises(ConfigError, match="fluid.nx"):
        turbagg.Simulation.from_case(tiny_case, set={"fluid.nx": 3})


def test_callbacks_and_runs_in_pieces_equal_one_run(tiny_case, tmp_path):
    """A run made in three calls (5 steps, to t = 0.1, to the end) ends in the same state, bit
    for bit, with the same timeseries, as one call; a callback every 0.03 time units is called at
    the start and at every third step (dt = 0.01)."""
    whole = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "whole", progress=False)
    whole.run()
    pieces = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "pieces", progress=False)
    seen = []
    pieces.add_callback(lambda s: seen.append((s.step, s.part("fluid").sample()["q"])), every=0.03)
    pieces.run(steps=5)
    assert pieces.step == 5
    pieces.run(until=0.1)
    assert pieces.step == 10
    summary = pieces.run()
    assert summary["finished"] and pieces.step == whole.step
    np.testing.assert_array_equal(pieces.part("fluid").state.u_hat, whole.part("fluid").state.u_hat)
    steps = [s for s, _ in seen]
    assert steps[0] == 0 and all(s % 3 == 0 for s in steps[1:]) and steps[1:] == sorted(set(steps[1:]))
    assert steps == [0] + list(range(3, whole.step + 1, 3))
    with h5py.File(tmp_path / "whole" / "run.h5") as a, h5py.File(tmp_path / "pieces" / "run.h5") as b:
        np.testing.assert_array_equal(a["timeseries/t"][...], b["timeseries/t"][...])
        np.testing.assert_array_equal(a["timeseries/q"][...], b["timeseries/q"][...])


def test_run_refuses_bad_targets_and_callbacks(tiny_case, tmp_path):
    sim = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "r", progress=False)
    with pytest.raises(ConfigError, match="beyond time.t_end"):
        sim.run(until=10.0)
    with pytest.raises(ConfigError, match="until or steps"):
        sim.run(until=0.1, steps=2)
    with pytest.raises(ConfigError, match="every must be a positive time"):
        sim.add_callback(print, every=0.0)
    with pytest.raises(ConfigError, match="not callable"):
        sim.add_callback(None, every=0.1)


def test_a_failed_call_leaves_a_run_that_the_next_call_continues(tiny_case, tmp_path):
    """A callback that raises stops run(); the next run() continues the same files (the
    checkpoint the first call wrote stays, the timeseries keeps its samples from t = 0) and
    ends where one uninterrupted run ends."""
    whole = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "whole", progress=False)
    whole.run()
    sim = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "r", progress=False)

    failed = []

    def fail_once_at_step_6(s):
        if s.step == 6 and not failed:
            failed.append(s.step)
            raise RuntimeError("diagnostic failed")

    sim.add_callback(fail_once_at_step_6, every=0.03)
    with pytest.raises(RuntimeError, match="diagnostic failed"):
        sim.run()
    assert sim.step == 6
    sim.run(steps=0)  # opens the files again and writes nothing new
    assert (tmp_path / "r" / "checkpoint.h5").is_file()
    sim.run()
    np.testing.assert_array_equal(sim.part("fluid").state.u_hat, whole.part("fluid").state.u_hat)
    with h5py.File(tmp_path / "whole" / "run.h5") as a, h5py.File(tmp_path / "r" / "run.h5") as b:
        np.testing.assert_array_equal(a["timeseries/t"][...], b["timeseries/t"][...])


def test_state_accessors_agree_with_what_the_run_writes(tmp_path):
    """At the end of a tiny coupled run, the accessors give what run.h5 holds for that time: the
    timeseries' q and ε, the last spectrum and snapshot, and the agglomerate measures that
    analysis of that snapshot gives; reading them does not change the run (the outputs of a run
    whose callback reads everything are bit for bit those of one that reads nothing)."""
    import sys
    from pathlib import Path

    from turbagg.analysis import analyze_snapshot

    sys.path.insert(0, str(Path(__file__).parent))
    from test_cli_coupled import TINY_COUPLED

    case = tmp_path / "coupled.toml"
    case.write_text(TINY_COUPLED)
    dense = {"particles.radius": 0.38, "particles.n_per_side": 8}  # 0.025 apart: agglomerates by t = 0.2
    plain = turbagg.Simulation.from_case(case, set=dense, out=tmp_path / "plain", progress=False)
    plain.run()
    sim = turbagg.Simulation.from_case(case, set=dense, out=tmp_path / "read", progress=False)
    sim.add_callback(lambda s: (s.fluid_statistics(), s.fluid_velocity(), s.spectrum(), s.particles(),
                                s.agglomerates()), every=0.05)
    sim.run()
    with h5py.File(tmp_path / "read" / "run.h5") as f, h5py.File(tmp_path / "plain" / "run.h5") as g:
        for name in f["timeseries"]:
            np.testing.assert_array_equal(f["timeseries"][name][()], g["timeseries"][name][()], err_msg=name)
        stats = sim.fluid_statistics()
        assert stats["q"] == f["timeseries/q"][-1] and stats["epsilon"] == f["timeseries/epsilon"][-1]
        k, e = sim.spectrum()
        np.testing.assert_array_equal(e, f["spectra/e"][()].reshape(-1, len(k))[-1])
        last = sorted(f["snapshots"], key=lambda n: f["snapshots"][n].attrs["t"])[-1]
        snap = {n: d[()] for n, d in f["snapshots"][last].items()}
    p = sim.particles()
    for name in ("x", "v", "omega", "radius", "contacts", "u_fluid", "strain_rate", "agglomerate_id"):
        np.testing.assert_array_equal(p[name], snap[name], err_msg=name)
    u = sim.fluid_velocity()
    assert u.shape == (3, 16, 16, 16) and 0.5 * np.mean(np.sum(u**2, axis=0)) == pytest.approx(stats["q"], rel=1e-12)
    res = sim.agglomerates()
    ref = analyze_snapshot(snap["x"], snap["radius"], snap["contacts"], 2 * np.pi, v=snap["v"], u=snap["u_fluid"],
                           strain_rate=snap["strain_rate"])
    assert res["n_agglomerates"] == ref["n_agglomerates"] > 0 and res["t"] == pytest.approx(0.2)
    assert res["mean_n_all"] == ref["mean_n_all"] and res["v_rel"] == ref["v_rel"]
    p["x"][:] = 0.0  # a copy
    assert sim.particles()["x"].any()


def test_a_fluid_run_has_no_particles(tiny_case, tmp_path):
    sim = turbagg.Simulation.from_case(tiny_case, out=tmp_path / "f", progress=False)
    assert sim.fluid_statistics()["q"] > 0
    with pytest.raises(KeyError, match="no particles"):
        sim.particles()
