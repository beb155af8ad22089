"""``turbagg bench coupled`` on a tiny case: the stand-in states, the projection that weights them
by the sub-stepped fraction and the bonded contacts per particle, and both read from a finished
run."""
import json

import numpy as np
import pytest

from turbagg.bench.coupled import (agglomerated_state, bench_coupled, substep_profile,
                                   tree_agglomerates_state)
from turbagg.cli import main
from turbagg.config import load_config

from test_cli_coupled import TINY_COUPLED  # same directory (pytest prepends it to sys.path)


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "coupled.toml"
    p.write_text(TINY_COUPLED)
    return p


@pytest.mark.parametrize("make", [agglomerated_state, tree_agglomerates_state])
def test_stand_in_states_touch_at_the_equilibrium_overlap(make):
    from scipy.spatial import cKDTree

    r, dc, box = 0.02, 1e-5, 2 * np.pi
    st = make(36**3, r, 10.0, dc, box)
    pairs = cKDTree(st.x, boxsize=box).query_pairs(2.2 * r, output_type="ndarray")
    d = st.x[pairs[:, 1]] - st.x[pairs[:, 0]]
    d -= box * np.round(d / box)
    dist = np.linalg.norm(d, axis=1)
    # every near pair is a contact at 1.211 delta_c overlap (2.2 r: no near misses)
    assert np.allclose(dist, 2 * r - 1.211 * dc, rtol=0, atol=1e-12)
    per_particle = len(pairs) / st.n
    if make is agglomerated_state:  # 4x4x4 cubes: 3 * 4 * 4 * 3 = 144 contacts per 64
        assert per_particle == 144 / 64
    else:  # trees: m - 1 contacts per m particles
        assert per_particle == pytest.approx(63 / 64, abs=1e-12)


def test_projection_mixes_states_by_fraction_and_contacts(tiny):
    f, c = 0.8, 1.2
    r = bench_coupled(load_config(str(tiny)), steps=1, warmup=0,
                      profile={"substepped_fraction": f, "bonded_per_substepped": c})
    assert r["collision_substeps"] == 10 and r["fluid_steps_to_t_end"] == 20
    pr = r["projection"]
    assert pr["substepped_fraction"] == f and pr["bonded_per_substepped"] == c
    for key in ("one_way", "two_way"):
        s = r["states"][key]
        assert s["dispersed"]["substepped_fraction"] == 0.0  # lattice: no pair within reach
        for name in ("agglomerated", "agglomerated_tree"):
            # every particle starts in a bonded agglomerate (the tiny case's fluid forces may
            # break a bond of the tree state within the timed step)
            assert s[name]["substepped_fraction"] > 0.99
        c_cube = s["agglomerated"]["bonded_per_particle"]
        c_tree = s["agglomerated_tree"]["bonded_per_particle"]
        assert c_tree < c < c_cube
        w = (c - c_tree) / (c_cube - c_tree)
        assert pr["cube_weight"] == pytest.approx(w)
        h = {n: st["step_s"] * 20 / 3600 for n, st in s.items()}
        for n, st in s.items():
            assert st["projected_hours"] == pytest.approx(h[n])
        agg = (1 - w) * h["agglomerated_tree"] + w * h["agglomerated"]
        assert r[f"projected_hours_{key}"] == pytest.approx((1 - f) * h["dispersed"] + f * agg)
    assert r["largest_term"] in r["split"]
    with pytest.raises(ValueError, match="substepped_fraction"):
        bench_coupled(load_config(str(tiny)), steps=1, warmup=0, profile={"substepped_fraction": 1.5})


def _fake_run(root, frac, bonded, n, finished=True):
    import h5py

    root.mkdir()
    with h5py.File(root / "run.h5", "w") as f:
        f["timeseries/substepped_fraction"] = frac
        f["timeseries/n_bonded"] = bonded
        f["snapshots/000000/x"] = np.zeros((n, 3))
    (root / "summary.json").write_text(json.dumps({"finished": finished}))
    return root


def test_fraction_from_a_finished_run(tiny, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(run), "--quiet"]) == 0
    import h5py

    with h5py.File(run / "run.h5", "r") as f:
        ref = float(np.mean(f["timeseries/substepped_fraction"][:]))
    prof = substep_profile(run)
    assert prof["substepped_fraction"] == ref
    # a run with contacts: f = mean(0, 0.5, 1) = 0.5, c = mean(0, 10, 30) / (0.5 * 40)
    fake = _fake_run(tmp_path / "fake", [0.0, 0.5, 1.0], [0, 10, 30], 40)
    prof = substep_profile(fake)
    assert prof["substepped_fraction"] == 0.5
    assert prof["bonded_per_substepped"] == pytest.approx((40 / 3) / 20)
    # never sub-stepped: no contacts per sub-stepped particle to report
    assert substep_profile(_fake_run(tmp_path / "none", [0.0, 0.0], [0, 0], 40))["bonded_per_substepped"] is None
    with pytest.raises(ValueError, match="not finished"):
        substep_profile(_fake_run(tmp_path / "partial", [0.0, 0.5], [0, 10], 40, finished=False))
    with pytest.raises(FileNotFoundError, match="run.h5"):
        substep_profile(tmp_path / "nowhere")
    # the command line: the profile of a run with contacts sets f and c of the projection
    fake2 = _fake_run(tmp_path / "fake2", [0.4, 0.6], [54, 54], 6**3)  # c = 54 / (0.5 * 216) = 0.5
    js = tmp_path / "b.json"
    assert main(["bench", "coupled", "--case", str(tiny), "--repeats", "1", "--fraction-from", str(fake2),
                 "--json", str(js)]) == 0
    r = json.loads(js.read_text())
    pr = r["projection"]
    assert pr["substepped_fraction"] == pytest.approx(0.5)
    assert pr["bonded_per_substepped"] == pytest.approx(0.5)
    c_tree = r["states"]["two_way"]["agglomerated_tree"]["bonded_per_particle"]
    assert 0.5 < c_tree and pr["cube_weight"] == 0.0  # c below the tree state: clipped, not extrapolated
    for key in ("one_way", "two_way"):
        s = r["states"][key]
        split = r[f"projected_split_{key}"]
        for term, v in split.items():
            assert v == pytest.approx(0.5 * s["dispersed"]["split_s"][term] + 0.5 * s["agglomerated_tree"]["split_s"][term])
    assert r["split"] == r["projected_split_two_way"]
    # the same profile given by hand
    js2 = tmp_path / "b2.json"
    assert main(["bench", "coupled", "--case", str(tiny), "--repeats", "1", "--substepped-fraction", "0.5",
                 "--bonded-per-substepped", "0.5", "--json", str(js2)]) == 0
    pr2 = json.loads(js2.read_text())["projection"]
    assert (pr2["substepped_fraction"], pr2["bonded_per_substepped"], pr2["cube_weight"]) == (0.5, 0.5, 0.0)
    assert main(["bench", "coupled", "--case", str(tiny), "--bonded-per-substepped", "0.5"]) == 2
    assert "--bonded-per-substepped" in capsys.readouterr().err
    assert main(["bench", "coupled", "--case", str(tiny), "--substepped-fraction", "2"]) == 2
    assert "--substepped-fraction" in capsys.readouterr().err
    assert main(["bench", "coupled", "--case", str(tiny), "--substepped-fraction", "0.5",
                 "--fraction-from", str(fake2)]) == 2
    assert main(["bench", "coupled", "--case", str(tiny), "--fraction-from", str(tmp_path / "partial")]) == 2
    assert "not finished" in capsys.readouterr().err


def test_tree_that_cannot_fit_raises():
    from turbagg.bench.coupled import _grow_tree

    with pytest.raises(ValueError, match="does not fit"):
        _grow_tree(8, h=1.0, radius=0.5, r_max=0.9, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="could not grow"):  # 64 particles in a sphere of 2 r
        _grow_tree(64, h=1.0, radius=0.5, r_max=1.0, rng=np.random.default_rng(0))
