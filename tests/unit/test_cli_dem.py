"""Runs of particles without fluid from the command line: output layout, conservation, resume,
and bad input that is refused before anything is written."""
import h5py
import numpy as np
import pytest

from turbagg.cli import main



def _all(path):
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda n, o: out.__setitem__(n, o[...]) if isinstance(o, h5py.Dataset) else None)
        return out


def test_dem_run_layout_and_momentum(dem_case, tmp_path):
    run = tmp_path / "run"
    assert main(["run", str(dem_case), "--out", str(run), "--quiet"]) == 0
    with h5py.File(run / "run.h5", "r") as f:
        ts = f["timeseries"]
        assert list(ts)[:5] == ["t", "kinetic_energy", "kinetic_energy_rot", "n_contacts", "n_bonded"]
        p = ts["momentum_particles"][...]
        assert p.shape == (9, 3)
        assert ts["n_bonded"][-1] > 0, "the adhesive gas should form bonds within t = 0.4"
        snaps = f["snapshots"]
        assert [snaps[s].attrs["t"] for s in snaps] == pytest.approx([0.0, 0.2, 0.4])
        last = snaps[list(snaps)[-1]]
        assert last["x"].shape == (125, 3) and last["radius"].shape == (125,)
        c = last["contacts"][...]
        assert c.ndim == 2 and c.shape[1] == 2 and len(c) == ts["n_bonded"][-1]
        m = 10 * 4 / 3 * np.pi * 0.3**3
        scale = m * np.abs(last["v"][...]).sum()
    # contacts are pairwise equal and opposite: total momentum stays at round-off level
    assert np.abs(p - p[0]).max() < 1e-12 * scale


def test_dem_resume_bit_for_bit(dem_case, tmp_path):
    full, split = tmp_path / "full", tmp_path / "split"
    assert main(["run", str(dem_case), "--out", str(full), "--quiet"]) == 0
    assert main(["run", str(dem_case), "--out", str(split), "--quiet", "--set", "time.t_end=0.2"]) == 0
    assert main(["run", "--resume", str(split), "--quiet", "--set", "time.t_end=0.4"]) == 0
    a, b = _all(full / "checkpoint.h5"), _all(split / "checkpoint.h5")
    assert a.keys() == b.keys()
    # the neighbour list is rebuilt on resume, so it may list other non-touching pairs (with
    # all-zero history); the history of every pair that has one must be identical
    for ck in (a, b):
        hist, keys = ck.pop("particles/history"), ck.pop("particles/history_keys")
        live = np.any(hist != 0, axis=1)
        ck["live_keys"], ck["live_hist"] = keys[live], hist[live]
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    ra, rb = _all(full / "run.h5"), _all(split / "run.h5")
    assert ra.keys() == rb.keys()
    for k in ra:
        assert np.array_equal(ra[k], rb[k]), k


def _write_csv(path, rows):
    path.write_text("x,y,z,vx,vy,vz,radius\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")


@pytest.mark.parametrize("rows, words", [
    ([(1, 1, 1, 0, 0, 0, 0.3), (1.3, 1, 1, 0, 0, 0, 0.3)], "particles 0 and 1 overlap"),
    ([(1, 1, 1, 0, 0, 0, 0.3), (7.0, 1, 1, 0, 0, 0, 0.3)], "particle 1: position"),
    ([(1, 1, 1, 0, 0, 0, 0.3), (3, 1, 1, 0, 0, 0, -0.1)], "particle 1: radius must be positive"),
    ([(1, 1, 1, 0, 0, 0, 0.3), (3, 1, "nan", 0, 0, 0, 0.3)], "column z row 1 is not finite"),
])
def test_bad_particle_file_is_refused_and_nothing_written(dem_case, tmp_path, rows, words, capsys):
    f = tmp_path / "p.csv"
    _write_csv(f, rows)
    run = tmp_path / "run"
    code = main(["run", str(dem_case), "--out", str(run), "--quiet", "--set", "particles.layout='file'",
                 "--set", f"particles.init='{f}'"])
    assert code == 2
    err = capsys.readouterr().err
    assert "particles.init" in err and words in err
    assert not run.exists()


def test_unresolved_collision_step_is_refused(dem_case, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", str(dem_case), "--out", str(run), "--quiet", "--set", "time.collision_substeps=1"]) == 2
    err = capsys.readouterr().err
    assert "collision" in err and "does not resolve the contact" in err
    assert not run.exists()


def test_show_prints_both_material_forms(dem_case, tmp_path, capsys):
    import json

    js = tmp_path / "d.json"
    assert main(["show", str(dem_case), "--json", str(js)]) == 0
    d = json.loads(js.read_text())["particles"]
    # E_eff = E_p / (2 (1 - sigma^2)) and El = E_eff / (rho_p U^2); Ad = 2 gamma / (rho_p U^2 d)
    assert d["e_eff"] == pytest.approx(1.82e6 / (2 * (1 - 0.09)))
    assert d["el"] == pytest.approx(d["e_eff"] / (10 * 0.285**2))
    assert d["ad"] == pytest.approx(2 * 0.2 / (10 * 0.285**2 * 0.6))
    assert d["substeps_per_contact"] == pytest.approx(d["t_contact"] / d["dt_c"])
    assert d["delta_c_over_r"] > 0 and d["a0_over_r"] > 0
    # the same material given in dimensionless form gives the same physical numbers
    dimless = tmp_path / "dimless.toml"
    dimless.write_text(dem_case.read_text().replace("surface_energy = 0.2",
                                        f"el = {d['el']!r}\nad = {d['ad']!r}\nvelocity_scale = 0.285"))
    js2 = tmp_path / "d2.json"
    assert main(["show", str(dimless), "--json", str(js2)]) == 0
    d2 = json.loads(js2.read_text())["particles"]
    for k in ("young_modulus", "surface_energy", "f_c", "t_contact"):
        assert d2[k] == pytest.approx(d[k], rel=1e-12), k
    # and giving both forms is refused, naming the section
    assert main(["show", str(dimless), "--set", "contact.surface_energy=0.2"]) == 2
    assert "contact: give either surface_energy or el/ad/velocity_scale" in capsys.readouterr().err
