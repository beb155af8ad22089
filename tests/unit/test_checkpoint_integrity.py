"""Checkpoints that are checked: every dataset and the root attributes carry SHA-256 digests,
the previous checkpoint is kept, and a resume passes over a corrupted or truncated newest one
(saying so) to continue from the previous one, or refuses when neither is sound."""
import errno
import hashlib
import os
import re

import h5py
import numpy as np
import pytest

from turbagg.cli import main


def _flip_bytes(path, dataset, n=8):
    """Invert ``n`` bytes in the middle of a contiguous dataset's data, in place."""
    with h5py.File(path, "r") as f:
        offset = f[dataset].id.get_offset()
        size = f[dataset].id.get_storage_size()
    assert offset is not None and size > n
    with open(path, "r+b") as fh:
        fh.seek(offset + size // 2)
        data = fh.read(n)
        fh.seek(offset + size // 2)
        fh.write(bytes(b ^ 0xFF for b in data))


def _truncate(path):
    os.truncate(path, os.path.getsize(path) // 2)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run_h5(run_dir):
    out = {}
    with h5py.File(run_dir / "run.h5", "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[...]) if isinstance(o, h5py.Dataset) else None)
    return out


def _assert_same_outputs(a, b):
    ra, rb = _run_h5(a), _run_h5(b)
    assert ra.keys() == rb.keys()
    for k in ra:
        assert np.array_equal(ra[k], rb[k], equal_nan=True), k
    with h5py.File(a / "checkpoint.h5", "r") as fa, h5py.File(b / "checkpoint.h5", "r") as fb:
        assert fa.attrs["step"] == fb.attrs["step"]
        for k in ("fluid/u_hat", "fluid/rhs_prev"):
            assert np.array_equal(fa[k][...], fb[k][...]), k


# -- the file format ----------------------------------------------------------------------------

def _arrays(seed):
    rng = np.random.default_rng(seed)
    return {"fluid/u_hat": rng.standard_normal((3, 8, 8, 5)) + 1j * rng.standard_normal((3, 8, 8, 5)),
            "particles/x": rng.random((10, 3)), "coupling/accumulated_steps": np.array(3, dtype=np.int64),
            "particles/history_keys": np.zeros(0, dtype=np.int64)}


def _attrs(step):
    return {"step": step, "t": step * 0.01, "dt": 0.01, "wall_s": 1.5, "config": "[fluid]\nn = 8\n",
            "version": "0", "git_hash": "unknown"}


def test_write_keeps_previous_and_both_verify(tmp_path):
    from turbagg.io.checkpoint import previous_path, read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    write_checkpoint(path, _arrays(2), _attrs(20))
    assert previous_path(path) == tmp_path / "checkpoint.prev.h5"
    new, new_attrs = read_checkpoint(path)
    old, old_attrs = read_checkpoint(previous_path(path))
    assert int(new_attrs["step"]) == 20 and int(old_attrs["step"]) == 10
    for k, v in _arrays(2).items():
        assert np.array_equal(new[k], v) and new[k].dtype == v.dtype, k
    assert np.array_equal(old["fluid/u_hat"], _arrays(1)["fluid/u_hat"])
    with h5py.File(path, "r") as f:
        assert all(len(f[k].attrs["sha256"]) == 64 for k in _arrays(2))
        assert len(f.attrs["sha256"]) == 64 and f.attrs["datasets"].split("\n") == sorted(_arrays(2))
    assert not (tmp_path / "checkpoint.h5.tmp").exists()


def test_bit_flip_inside_a_dataset_is_caught(tmp_path):
    from turbagg.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    _flip_bytes(path, "fluid/u_hat")
    with pytest.raises(CheckpointError, match=r"checkpoint\.h5: dataset fluid/u_hat fails its SHA-256 checksum"):
        read_checkpoint(path)


@pytest.mark.parametrize("name, value", [("step", 11), ("t", 0.5), ("dt", 0.02), ("config", "[fluid]\nn = 16\n")])
def test_changed_root_attribute_is_caught(tmp_path, name, value):
    from turbagg.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    with h5py.File(path, "r+") as f:
        f.attrs[name] = value
    with pytest.raises(CheckpointError, match="root attributes .* fail their SHA-256 checksum"):
        read_checkpoint(path)


def test_lost_dataset_is_caught(tmp_path):
    from turbagg.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    with h5py.File(path, "r+") as f:
        del f["particles/x"]
    with pytest.raises(CheckpointError, match="dataset particles/x missing"):
        read_checkpoint(path)


def test_truncated_checkpoint_is_caught(tmp_path):
    from turbagg.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    _truncate(path)
    with pytest.raises(CheckpointError, match=r"checkpoint\.h5: not a readable HDF5 file \(.*truncated"):
        read_checkpoint(path)


def test_failed_write_removes_the_temporary_file_and_keeps_both(tmp_path, monkeypatch):
    from turbagg.io.checkpoint import read_checkpoint, write_checkpoint

    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, _arrays(1), _attrs(10))
    write_checkpoint(path, _arrays(2), _attrs(20))
    before = {p.name: _sha(p) for p in tmp_path.iterdir()}

    def full_disk(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_checkpoint(path, _arrays(3), _attrs(30))
    monkeypatch.undo()
    assert {p.name: _sha(p) for p in tmp_path.iterdir()} == before
    assert int(read_checkpoint(path)[1]["step"]) == 20


def test_unchecked_legacy_checkpoint_still_reads(tmp_path):
    """A checkpoint written before checksums existed is read (and reported as unverified)."""
    from turbagg.io.checkpoint import load_sound_checkpoint

    path = tmp_path / "checkpoint.h5"
    with h5py.File(path, "w") as f:
        for k, v in _attrs(10).items():
            f.attrs[k] = v
        for k, v in _arrays(1).items():
            f.create_dataset(k, data=v)
    loaded = load_sound_checkpoint(path)
    assert loaded.path == path and not loaded.verified and loaded.problems == []
    assert np.array_equal(loaded.arrays["particles/x"], _arrays(1)["particles/x"])


# -- resume from the command line ---------------------------------------------------------------

def _split_run(tiny_case, run_dir):
    """Run to t = 0.1 with checkpoints every 0.05: newest at t = 0.1, previous at t = 0.05."""
    assert main(["run", str(tiny_case), "--out", str(run_dir), "--quiet", "--set", "time.t_end=0.1",
                 "--set", "output.checkpoint_interval=0.05"]) == 0
    with h5py.File(run_dir / "checkpoint.prev.h5", "r") as f:
        assert int(f.attrs["step"]) == 5


@pytest.mark.parametrize("damage, words", [
    (lambda p: _flip_bytes(p, "fluid/u_hat"), "dataset fluid/u_hat fails its SHA-256 checksum"),
    (_truncate, "not a readable HDF5 file"),
], ids=["bit-flip", "truncated"])
def test_resume_passes_over_a_damaged_newest_checkpoint(tiny_case, tmp_path, capsys, damage, words):
    full, split = tmp_path / "full", tmp_path / "split"
    assert main(["run", str(tiny_case), "--out", str(full), "--quiet"]) == 0
    _split_run(tiny_case, split)
    damage(split / "checkpoint.h5")
    damaged = _sha(split / "checkpoint.h5")
    capsys.readouterr()
    assert main(["run", "--resume", str(split), "--quiet", "--set", "time.t_end=0.2"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("resume:")]
    assert len(lines) == 1, err
    assert f"{split / 'checkpoint.h5'}: {words}" in lines[0]
    assert f"continuing from {split / 'checkpoint.prev.h5'} (t = 0.05)" in lines[0]
    assert "Traceback" not in err
    # the damaged file is kept aside, and the run (its rows after t = 0.05 dropped and written
    # again from the older checkpoint) is the same as one never interrupted
    assert _sha(split / "checkpoint.bad.h5") == damaged
    _assert_same_outputs(full, split)


def test_resume_refuses_when_no_checkpoint_is_sound(tiny_case, tmp_path, capsys):
    run = tmp_path / "run"
    _split_run(tiny_case, run)
    _flip_bytes(run / "checkpoint.h5", "fluid/rhs_prev")
    _truncate(run / "checkpoint.prev.h5")
    before = {p.name: _sha(p) for p in run.iterdir()}
    capsys.readouterr()
    assert main(["run", "--resume", str(run), "--quiet", "--set", "time.t_end=0.2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"turbagg: error: cannot resume {run}: no sound checkpoint")
    assert f"{run / 'checkpoint.h5'}: dataset fluid/rhs_prev fails its SHA-256 checksum" in err
    assert f"{run / 'checkpoint.prev.h5'}: not a readable HDF5 file" in err
    assert {p.name: _sha(p) for p in run.iterdir()} == before


def test_run_error_names_a_checkpoint_that_was_verified(tiny_case, tmp_path, capsys):
    """A run that stops on a numerical failure after resuming past a corrupted checkpoint names
    a sound one as the last good checkpoint, never the corrupted file."""
    run = tmp_path / "run"
    blow_up = ["--set", "fluid.cfl_max=0.3", "--set", "forcing.power=20", "--set", "time.t_end=5.0",
               "--set", "output.checkpoint_interval=0.02", "--set", "output.interval=0.01"]
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet"] + blow_up) == 3
    _flip_bytes(run / "checkpoint.h5", "fluid/u_hat")
    corrupted = _sha(run / "checkpoint.h5")
    capsys.readouterr()
    assert main(["run", "--resume", str(run), "--quiet"]) == 3
    err = capsys.readouterr().err
    named = re.search(r"the last good checkpoint is (\S+?),? t = ", err)
    assert named, err
    from turbagg.io.checkpoint import read_checkpoint

    path = named.group(1)
    assert _sha(type(run)(path)) != corrupted
    arrays, attrs = read_checkpoint(path)
    assert np.isfinite(arrays["fluid/u_hat"]).all()
    failed_step = int(re.search(r"at step (\d+)", err).group(1))
    assert 0 < int(attrs["step"]) < failed_step


def test_corrupted_checkpoint_as_initial_field_is_refused(tiny_case, tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["run", str(tiny_case), "--out", str(first), "--quiet", "--set", "time.t_end=0.05"]) == 0
    _flip_bytes(first / "checkpoint.h5", "fluid/u_hat")
    capsys.readouterr()
    assert main(["run", str(tiny_case), "--out", str(second), "--quiet",
                 "--set", f"fluid.init='{first / 'checkpoint.h5'}'"]) == 2
    err = capsys.readouterr().err
    assert "fluid.init" in err and "fluid/u_hat fails its SHA-256 checksum" in err
    assert not (second / "run.h5").exists()
