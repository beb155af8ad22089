"""``turbagg bench coupled`` on a tiny case: the documented keys, the projection that weights the
two particle states by the sub-stepped fraction, and that fraction read from a finished run."""
import json

import numpy as np
import pytest

from turbagg.bench.coupled import bench_coupled, mean_substepped_fraction
from turbagg.cli import main
from turbagg.config import load_config

from test_cli_coupled import TINY_COUPLED  # same directory (pytest prepends it to sys.path)


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "coupled.toml"
    p.write_text(TINY_COUPLED)
    return p


def test_projection_weights_states_by_substepped_fraction(tiny):
    f = 0.8
    r = bench_coupled(load_config(str(tiny)), steps=1, warmup=0, substepped_fraction=f)
    assert r["substepped_fraction_assumed"] == f
    assert r["collision_substeps"] == 10 and r["fluid_steps_to_t_end"] == 20
    for key in ("one_way", "two_way"):
        s = r["states"][key]
        assert s["dispersed"]["substepped_fraction"] == 0.0  # lattice: no pair within reach
        assert s["agglomerated"]["substepped_fraction"] == 1.0  # every particle in a bonded cube
        assert s["agglomerated"]["contacts"] > 0
        for st in s.values():
            assert st["projected_hours"] == pytest.approx(st["step_s"] * 20 / 3600)
        assert r[f"projected_hours_{key}"] == pytest.approx(
            (1 - f) * s["dispersed"]["projected_hours"] + f * s["agglomerated"]["projected_hours"])
    assert r["largest_term"] in r["split"]
    with pytest.raises(ValueError, match="substepped_fraction"):
        bench_coupled(load_config(str(tiny)), steps=1, warmup=0, substepped_fraction=1.5)


def test_fraction_from_a_finished_run(tiny, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(run), "--quiet"]) == 0
    import h5py

    with h5py.File(run / "run.h5", "r") as f:
        ref = float(np.mean(f["timeseries/substepped_fraction"][:]))
    assert mean_substepped_fraction(run) == ref
    with pytest.raises(FileNotFoundError, match="run.h5"):
        mean_substepped_fraction(tmp_path / "nowhere")
    js = tmp_path / "b.json"
    assert main(["bench", "coupled", "--case", str(tiny), "--repeats", "1", "--fraction-from", str(run),
                 "--json", str(js)]) == 0
    assert json.loads(js.read_text())["substepped_fraction_assumed"] == ref
    assert main(["bench", "coupled", "--case", str(tiny), "--substepped-fraction", "2"]) == 2
    assert "--substepped-fraction" in capsys.readouterr().err
