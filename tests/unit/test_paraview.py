"""What ParaView shows is what the run wrote: the fields of fields.h5 in XDMF's axis order, and,
where ParaView's pvpython is installed, tools/paraview_check.py reading run.xdmf at every time,
compared value by value with run.h5 and fields.h5, and a PNG of the particles on their own block."""
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import turbagg

ROOT = Path(__file__).resolve().parents[2]
DENSE = {"particles.radius": 0.38, "particles.n_per_side": 8, "output.field_interval": 0.1}


@pytest.fixture
def coupled_run(tmp_path):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_cli_coupled import TINY_COUPLED

    case = tmp_path / "coupled.toml"
    case.write_text(TINY_COUPLED)
    sim = turbagg.Simulation.from_case(case, set=DENSE, out=tmp_path / "run", progress=False)
    sim.run()
    return sim


def test_fields_are_stored_x_fastest_as_xdmf_reads_them(coupled_run):
    """u[k, j, i, c] of fields.h5 is component c at the node (i, j, k)·Δx: the last field is the
    final velocity of the run, node by node (fails with the (i, j, k) order written before,
    which ParaView showed with x and z exchanged)."""
    u = coupled_run.fluid_velocity()  # (3, N_x, N_y, N_z)
    with h5py.File(coupled_run.out / "fields.h5") as f:
        last = f["fields"][sorted(f["fields"])[-1]]["u"]
        assert last.attrs["layout"] == "z, y, x, component"
        stored = last[()]
    n = u.shape[1]
    i, j, k = 3, 5, 11
    np.testing.assert_array_equal(stored[k, j, i], u[:, i, j, k].astype(np.float32))
    np.testing.assert_array_equal(stored, np.transpose(u, (3, 2, 1, 0)).astype(np.float32))
    assert n == 16 and not np.array_equal(stored, np.moveaxis(u, 0, -1).astype(np.float32))


PVPYTHON = shutil.which("pvpython")
XVFB = shutil.which("xvfb-run")


@pytest.mark.skipif(PVPYTHON is None or XVFB is None, reason="ParaView (pvpython) and xvfb-run are not installed")
def test_paraview_reads_every_time_as_written(coupled_run, tmp_path):
    out = tmp_path / "pv"
    for attempt in range(3):  # pvpython under xvfb-run now and then aborts at start-up: retry
        res = subprocess.run([XVFB, "-a", PVPYTHON, str(ROOT / "tools" / "paraview_check.py"), str(coupled_run.out),
                              str(out)], capture_output=True, text=True, timeout=300)
        if res.returncode == 0:
            break
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    pv = np.load(out / "paraview.npz")
    times = pv["times"]
    with h5py.File(coupled_run.out / "run.h5") as f, h5py.File(coupled_run.out / "fields.h5") as g:
        snaps = sorted(f["snapshots"].values(), key=lambda s: s.attrs["t"])
        fields = sorted(g["fields"].values(), key=lambda s: s.attrs["t"])
        np.testing.assert_allclose(times, [s.attrs["t"] for s in snaps])
        assert [s.attrs["t"] for s in fields] == pytest.approx(list(times))
        for i, (snap, field) in enumerate(zip(snaps, fields)):
            np.testing.assert_array_equal(pv[f"particles/{i}/points"], snap["x"][()])
            for name in ("agglomerate_id", "radius", "v", "u_fluid", "strain_rate"):
                np.testing.assert_array_equal(pv[f"particles/{i}/{name}"], snap[name][()], err_msg=name)
            # every grid node: ParaView's coordinates index the stored field
            u = field["u"][()]
            n = u.shape[0]
            idx = np.rint(pv[f"fluid/{i}/points"] / (2 * np.pi / n)).astype(int)
            np.testing.assert_allclose(pv[f"fluid/{i}/points"], idx * 2 * np.pi / n, atol=1e-6)
            np.testing.assert_array_equal(pv[f"fluid/{i}/u"], u[idx[:, 2], idx[:, 1], idx[:, 0]])
    # and at the last time the velocity ParaView gives at (x, y, z) is the run's velocity there
    phys = coupled_run.fluid_velocity()
    np.testing.assert_array_equal(pv[f"fluid/{len(times) - 1}/u"], phys[:, idx[:, 0], idx[:, 1], idx[:, 2]].T.astype(np.float32))
    assert (out / "particles.png").stat().st_size > 20_000


def test_a_run_resumed_into_an_older_fields_file_holds_one_layout(tmp_path):
    """fields.h5 written before the layout attribute (u[i, j, k, c]) is rewritten in the current
    layout when a resumed run appends to it."""
    from turbagg.io.h5 import FIELD_LAYOUT, FieldWriter

    rng = np.random.default_rng(0)
    u = rng.normal(size=(3, 4, 5, 6))  # (c, x, y, z): distinct sizes catch a wrong axis order
    path = tmp_path / "fields.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("fields/000000/u", data=np.moveaxis(u, 0, -1).astype(np.float32))
        f["fields/000000"].attrs["t"] = 0.0
    w = FieldWriter(path, {}, append=True)
    w.write(1.0, u)
    with h5py.File(path) as f:
        for name in ("000000", "000001"):
            ds = f["fields"][name]["u"]
            assert ds.attrs["layout"] == FIELD_LAYOUT and ds.shape == (6, 5, 4, 3)
            np.testing.assert_array_equal(ds[()], np.transpose(u, (3, 2, 1, 0)).astype(np.float32))
