"""A full disk during any write (checkpoint, run.h5 rows, snapshots, fields.h5, run.xdmf,
summary.json) stops the run with exit status 74 and one line naming the file and what is kept;
the partial write is removed, every earlier output stays readable, and a resume from the last
checkpoint ends with the same outputs as a run that never stopped.

The full disk is simulated by making one library call of the write path (os.fsync, or an h5py
write) raise OSError(ENOSPC) once."""
import errno
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from turbagg.cli import main


#: Fluid runs write fields at t = 0, 0.15 and 0.2 (the end); checkpoints at 0, 0.1, 0.2.
FLUID_SET = ["--set", "output.field_interval=0.15"]


def _enospc():
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _fail_fsync(monkeypatch, name, nth):
    """os.fsync raises ENOSPC on the ``nth`` fsync of a file called ``name``."""
    real, seen = os.fsync, [0]

    def fsync(fd):
        if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")) == name:
            seen[0] += 1
            if seen[0] == nth:
                raise _enospc()
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def _fail_h5_call(monkeypatch, cls, method, when):
    """``cls.method`` (an h5py write) raises ENOSPC once, the first time ``when(obj, *args)``."""
    real, done = getattr(cls, method), [False]

    def wrapper(self, *args, **kwargs):
        if not done[0] and when(self, *args):
            done[0] = True
            raise _enospc()
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cls, method, wrapper)


def _in_file(obj, name):
    return os.path.basename(obj.file.filename) == name


FAULTS = {
    # the checkpoint at t = 0.2: the one at t = 0.1 is the last good one
    "checkpoint.h5": lambda mp: _fail_fsync(mp, "checkpoint.h5.tmp", 3),
    # the row at t = 0.15, after t and other columns of that row were already appended
    "run.h5 timeseries": lambda mp: _fail_h5_call(
        mp, h5py.Dataset, "__setitem__",
        lambda ds, key, *a: _in_file(ds, "run.h5") and ds.name == "/timeseries/q" and key == 3),
    # the field at t = 0.15, inside its already created group
    "fields.h5": lambda mp: _fail_h5_call(
        mp, h5py.Group, "create_dataset",
        lambda g, name, *a: _in_file(g, "fields.h5") and name == "u" and abs(g.attrs.get("t", -1) - 0.15) < 1e-9),
    "run.xdmf": lambda mp: _fail_fsync(mp, "run.xdmf.tmp", 2),
    "summary.json": lambda mp: _fail_fsync(mp, "summary.json.tmp", 1),
    # the snapshot at t = 0.2, after its x was written
    "snapshot": lambda mp: _fail_h5_call(
        mp, h5py.Group, "create_dataset",
        lambda g, name, *a: _in_file(g, "run.h5") and name == "v" and abs(g.attrs.get("t", -1) - 0.2) < 1e-9),
}

#: fault → (config, failing file, t of the checkpoint the resume continues from)
CASES = {
    "checkpoint.h5": ("fluid", "checkpoint.h5", 0.1),
    "run.h5 timeseries": ("fluid", "run.h5", 0.1),
    "fields.h5": ("fluid", "fields.h5", 0.1),
    "run.xdmf": ("fluid", "run.xdmf", 0.1),
    "summary.json": ("fluid", "summary.json", 0.2),
    "snapshot": ("dem", "run.h5", 0.1),
}


@pytest.fixture
def case_file(tiny_case, dem_case):
    def pick(kind):
        return tiny_case if kind == "fluid" else dem_case
    return pick


def _outputs(run_dir):
    """Every dataset of run.h5 and fields.h5, by file and path."""
    out = {}
    for name in ("run.h5", "fields.h5"):
        if (run_dir / name).exists():
            with h5py.File(run_dir / name, "r") as f:
                f.visititems(lambda n, o: out.__setitem__(f"{name}:{n}", o[...])
                             if isinstance(o, h5py.Dataset) else None)
    return out


def _assert_readable_and_whole(run_dir):
    """The files left behind open, hold equal-length timeseries and only complete groups."""
    assert not list(run_dir.glob("*.tmp")), "a partial file was left behind"
    with h5py.File(run_dir / "run.h5", "r") as f:
        lengths = {ds.shape[0] for ds in f["timeseries"].values()}
        assert len(lengths) == 1, lengths
        if "spectra" in f:
            assert f["spectra/t"].shape[0] == f["spectra/e"].shape[0]
        for g in f.get("snapshots", {}).values():
            assert "t" in g.attrs and {"x", "v", "omega", "radius", "contacts"} <= set(g)
    if (run_dir / "fields.h5").exists():
        with h5py.File(run_dir / "fields.h5", "r") as f:
            for g in f["fields"].values():
                assert "t" in g.attrs and "u" in g
    if (run_dir / "run.xdmf").exists():
        ET.parse(run_dir / "run.xdmf")


@pytest.mark.parametrize("fault", list(FAULTS))
def test_full_disk_stops_cleanly_and_resume_continues(fault, case_file, tmp_path, capsys, monkeypatch):
    from turbagg.io.checkpoint import read_checkpoint

    kind, target, t_resume = CASES[fault]
    cfg = case_file(kind)
    extra = FLUID_SET if kind == "fluid" else []
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main(["run", str(cfg), "--out", str(full), "--quiet"] + extra) == 0

    FAULTS[fault](monkeypatch)
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(cut), "--quiet"] + extra) == 74
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"turbagg: output failed: could not write {cut / target} (No space left on device)")
    assert f"kept: {cut / 'checkpoint.h5'} (t = {t_resume:g})" in lines[0]

    _assert_readable_and_whole(cut)
    arrays, attrs = read_checkpoint(cut / "checkpoint.h5")
    assert float(attrs["t"]) == pytest.approx(t_resume)

    assert main(["run", "--resume", str(cut), "--quiet"]) == 0
    a, b = _outputs(full), _outputs(cut)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert (cut / "summary.json").is_file()


def test_too_little_free_space_stops_before_writing(tiny_case, tmp_path, capsys, monkeypatch):
    """Less free space than a write needs (plus a margin) stops the run before the write starts,
    so HDF5 never runs out of space half-way through a file."""
    import shutil

    real, calls = shutil.disk_usage, [0]

    def nearly_full(path):
        calls[0] += 1
        usage = real(path)
        return usage._replace(free=2**20) if calls[0] > 12 else usage

    run = tmp_path / "run"
    monkeypatch.setattr(shutil, "disk_usage", nearly_full)
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet"]) == 74
    monkeypatch.undo()
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "only 1.0 MiB free on its disk" in err and "nothing was written" in err
    _assert_readable_and_whole(run)
    assert main(["run", "--resume", str(run), "--quiet"]) == 0
