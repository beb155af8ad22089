"""Coupled runs from the command line: exact momentum exchange, one-way leaves the fluid
untouched, bit-for-bit resume, the particle-size warning and the automatic spin-up."""
import h5py
import numpy as np
import pytest

from turbagg.cli import main

TINY_COUPLED = """
description = "tiny coupled run"
[fluid]
n = 16
nu = 0.02
dt = 0.01
init = "random"
seed = 2
init_energy = 0.1
init_k_peak = 2.0
[forcing]
power = 0.01
k_f = 2.5
[particles]
layout = "lattice"
n_per_side = 6
radius = 0.1
density = 10.0
[contact]
surface_energy = 0.5
[coupling]
mode = "two-way"
[time]
t_end = 0.2
particle_substeps = 5
collision_substeps = 10
[output]
interval = 0.05
spectrum_interval = 0.1
snapshot_interval = 0.1
checkpoint_interval = 0.1
progress = false
"""


@pytest.fixture
def coupled_case(tmp_path):
    p = tmp_path / "coupled.toml"
    p.write_text(TINY_COUPLED)
    return p


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[...]) if isinstance(o, h5py.Dataset) else None)
    return out


def test_two_way_conserves_total_momentum(coupled_case, tmp_path):
    run = tmp_path / "run"
    assert main(["run", str(coupled_case), "--out", str(run), "--quiet"]) == 0
    d = _datasets(run / "run.h5")
    total = d["timeseries/momentum_fluid"] + d["timeseries/momentum_particles"]
    scale = np.abs(d["timeseries/momentum_particles"]).max() + np.abs(d["timeseries/momentum_fluid"]).max()
    # the fluid receives exactly minus the particles' impulse every step (physics.md §3)
    assert np.abs(total - total[0]).max() <= 1e-12 * scale
    assert np.abs(d["timeseries/momentum_fluid"] - d["timeseries/momentum_fluid"][0]).max() > 1e-6 * scale
    for name in ("u_fluid", "vorticity_fluid", "strain_rate", "slip", "agglomerate_id"):
        assert f"snapshots/000002/{name}" in d
    assert d["snapshots/000002/u_fluid"].shape == (216, 3)


def test_one_way_fluid_is_bit_for_bit_particle_free(coupled_case, tmp_path):
    one, free = tmp_path / "one", tmp_path / "free"
    assert main(["run", str(coupled_case), "--out", str(one), "--quiet", "--set", "coupling.mode='one-way'"]) == 0
    fluid_only = tmp_path / "fluid.toml"
    fluid_only.write_text(TINY_COUPLED.split("[particles]")[0] + "[time]\nt_end = 0.2\n[output]"
                          + TINY_COUPLED.split("[output]")[1])
    assert main(["run", str(fluid_only), "--out", str(free), "--quiet"]) == 0
    a, b = _datasets(one / "checkpoint.h5"), _datasets(free / "checkpoint.h5")
    assert np.array_equal(a["fluid/u_hat"], b["fluid/u_hat"])
    assert np.array_equal(a["fluid/rhs_prev"], b["fluid/rhs_prev"])
    ra, rb = _datasets(one / "run.h5"), _datasets(free / "run.h5")
    for k in ("timeseries/q", "timeseries/epsilon", "spectra/e"):
        assert np.array_equal(ra[k], rb[k]), k


def test_coupled_resume_is_bit_for_bit(coupled_case, tmp_path):
    full, split = tmp_path / "full", tmp_path / "split"
    assert main(["run", str(coupled_case), "--out", str(full), "--quiet"]) == 0
    assert main(["run", str(coupled_case), "--out", str(split), "--quiet", "--set", "time.t_end=0.1"]) == 0
    assert main(["run", "--resume", str(split), "--quiet", "--set", "time.t_end=0.2"]) == 0
    a, b = _datasets(full / "checkpoint.h5"), _datasets(split / "checkpoint.h5")
    for ck in (a, b):  # the neighbour list is rebuilt on resume: compare pairs that have a history
        hist, keys = ck.pop("particles/history"), ck.pop("particles/history_keys")
        live = np.any(hist != 0, axis=1)
        ck["live_keys"], ck["live_hist"] = keys[live], hist[live]
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    ra, rb = _datasets(full / "run.h5"), _datasets(split / "run.h5")
    assert ra.keys() == rb.keys()
    for k in ra:
        assert np.array_equal(ra[k], rb[k], equal_nan=True), k


def test_large_particles_warn_naming_the_field(coupled_case, tmp_path):
    with pytest.warns(UserWarning, match="particles.radius"):
        main(["run", str(coupled_case), "--out", str(tmp_path / "run"), "--quiet", "--set", "particles.radius=0.45",
              "--set", "particles.n_per_side=3", "--set", "time.t_end=0.01"])


def test_missing_spinup_checkpoint_spins_up_and_says_so(coupled_case, tmp_path, capsys):
    run = tmp_path / "run"
    missing = tmp_path / "nowhere" / "checkpoint.h5"
    assert main(["run", str(coupled_case), "--out", str(run), "--quiet", "--set", f"fluid.init='{missing}'",
                 "--set", "fluid.dt=0.05", "--set", "time.t_end=0.05",
                 "--set", "time.particle_substeps=10", "--set", "time.collision_substeps=30"]) == 0
    err = capsys.readouterr().err
    assert "not found" in err and "spinning up the fluid without particles for t = 40" in err
    with h5py.File(run / "run.h5", "r") as f:
        q0 = f["timeseries/q"][0]
    # 40 time units of forcing at P = 0.01 move q far from the initial 0.1
    assert abs(q0 - 0.1) > 0.01


def test_xdmf_sidecar_references_existing_datasets(coupled_case, tmp_path):
    """run.xdmf describes every particle snapshot and fluid field; each HDF5 reference in it
    names a dataset of the stated shape (what ParaView's XDMF reader resolves)."""
    import xml.etree.ElementTree as ET

    run = tmp_path / "run"
    assert main(["run", str(coupled_case), "--out", str(run), "--quiet", "--set", "output.field_interval=0.1"]) == 0
    root = ET.parse(run / "run.xdmf").getroot()
    collections = {g.get("Name"): g for g in root.iter("Grid") if g.get("GridType") == "Collection"}
    assert set(collections) == {"particles", "fluid"}
    assert len(collections["particles"].findall("Grid")) == 3  # t = 0, 0.1, 0.2
    assert len(collections["fluid"].findall("Grid")) == 3
    n_items = 0
    for item in root.iter("DataItem"):
        if item.get("Format") != "HDF":
            continue
        fname, path = item.text.strip().split(":", 1)
        dims = tuple(int(v) for v in item.get("Dimensions").split())
        with h5py.File(run / fname, "r") as f:
            assert f[path].shape == dims, path
        n_items += 1
    assert n_items > 20
    with h5py.File(run / "fields.h5", "r") as f, h5py.File(run / "checkpoint.h5", "r") as ck:
        u = f["fields/000002/u"][...]
        assert u.shape == (16, 16, 16, 3)
        # the stored field is the final velocity: its mean is the k = 0 mode of the checkpoint
        np.testing.assert_allclose(u.reshape(-1, 3).mean(axis=0), ck["fluid/u_hat"][:, 0, 0, 0].real, atol=1e-6)


def test_summary_is_strict_json_without_nan(coupled_case, tmp_path):
    """Agglomerate measures are NaN in run.h5 while no agglomerate exists; summary.json gives
    the mean of the finite samples, or null, never NaN (not valid JSON)."""
    import json

    run = tmp_path / "run"
    assert main(["run", str(coupled_case), "--out", str(run), "--quiet"]) == 0
    text = (run / "summary.json").read_text()
    s = json.loads(text, parse_constant=lambda c: pytest.fail(f"summary.json holds {c}"))
    with h5py.File(run / "run.h5", "r") as f:
        v = f["timeseries/v_par"][:]
    finite = v[np.isfinite(v)]
    assert s["mean"]["v_par"] == (pytest.approx(finite.mean()) if finite.size else None)


def test_a_run_from_a_checkpoint_plans_its_ffts_with_the_checkpoints_wisdom(coupled_case, tmp_path, monkeypatch):
    """A run started from a spin-up checkpoint (fluid.init) imports the FFT plans the checkpoint
    carries, so every run started from it transforms with the spin-up's plans whatever the
    planner's timings in its own process (two processes from one start measured 3.5e-18 apart
    in epsilon after 100 steps without it: round-off that grows into another realisation)."""
    import pyfftw

    from turbagg.config import load_config
    from turbagg.run.compose import compose
    from turbagg.run.simulation import Simulation

    fluid_only = load_config("tgv", ["fluid.n=16", "time.t_end=0.02"])
    Simulation.create(fluid_only, tmp_path / "f", progress=False).run()
    ck = tmp_path / "f" / "checkpoint.h5"
    with h5py.File(ck) as f:
        stored = tuple(bytes(f[f"fft/wisdom{i}"][()].tobytes()) for i in range(3))
    imported = []
    real = pyfftw.import_wisdom
    monkeypatch.setattr(pyfftw, "import_wisdom", lambda w: imported.append(tuple(w)) or real(w))
    compose(load_config(str(coupled_case), [f"fluid.init='{ck}'", "fluid.n=16"]))
    assert stored in imported
    imported.clear()
    compose(load_config(str(coupled_case)))  # a random start: nothing to import
    assert imported == []


def test_particles_start_with_the_fluid_or_at_rest_and_rest_relaxes_at_the_drag_rate(coupled_case, tmp_path):
    """coupling.initial_velocity: "fluid" starts v = u(X) (the slip is zero to round-off: two
    interpolations of one field), "rest" starts v = Omega = 0 exactly. From rest, the particles
    take up the fluid velocity at the drag's rate: after t = 0.2 the mean of v.u / u.u lies
    between the Stokes value 1 - exp(-t/tau_p) (tau_p = rho_p d^2 / (18 mu) = 1.11; every
    correction of the drag law only adds drag) and the same with the Schiller-Naumann factor at
    twice the run's largest particle Reynolds number."""
    fluid, rest = tmp_path / "fluid", tmp_path / "rest"
    assert main(["run", str(coupled_case), "--out", str(fluid), "--quiet"]) == 0
    assert main(["run", str(coupled_case), "--out", str(rest), "--quiet", "--set", "coupling.initial_velocity=rest"]) == 0
    a, b = _datasets(fluid / "run.h5"), _datasets(rest / "run.h5")
    u0 = a["snapshots/000000/u_fluid"]
    np.testing.assert_allclose(a["snapshots/000000/v"], u0, rtol=0, atol=1e-12 * np.abs(u0).max())
    np.testing.assert_array_equal(b["snapshots/000000/u_fluid"], u0)
    assert not b["snapshots/000000/v"].any() and not b["snapshots/000000/omega"].any()
    v, u = b["snapshots/000002/v"], b["snapshots/000002/u_fluid"]
    taken = float((v * u).sum() / (u * u).sum())
    tau_p, t = 10.0 * 0.2 ** 2 / (18 * 0.02), 0.2
    re_max = 2 * np.abs(u0).max() * np.sqrt(3) * 0.2 / 0.02
    assert 1 - np.exp(-t / tau_p) <= taken <= 1 - np.exp(-t * (1 + 0.15 * re_max ** 0.687) / tau_p)
