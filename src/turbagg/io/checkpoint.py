"""Checkpoints: everything needed to continue a run bit-for-bit (design rule 7), written so that
they can be checked and so that a sound one always survives.

A checkpoint is one HDF5 file whose datasets are named by path (``fluid/u_hat``,
``fluid/rhs_prev``, ``particles/x``, ...) and whose root attributes hold scalars (step counter,
time, Δt, wall time) plus the provenance of :mod:`turbagg.io.provenance`.

Checksums: every dataset carries an attribute ``sha256``, the SHA-256 digest of its dtype,
shape and bytes; the root attribute ``datasets`` lists the dataset names (one a line) and the
root attribute ``sha256`` is the digest of every other root attribute, names and values, so a
changed step, t or dt, a lost dataset and a flipped bit anywhere in the data are all caught by
:func:`read_checkpoint`. A file that HDF5 cannot open (a truncated one) is caught there too.

Rotation: the new checkpoint is written to ``checkpoint.h5.tmp`` and fsynced; then the newest
checkpoint becomes ``checkpoint.prev.h5``, the temporary file becomes ``checkpoint.h5`` and the
folder is fsynced. A crash at any moment leaves at least one complete checkpoint; a failed write
removes the temporary file and leaves both older checkpoints as they were.
:func:`load_sound_checkpoint` resumes from the newest checkpoint that passes its checks.
The small text files of a run (config.toml, summary.json, run.xdmf) are written the same way,
through a fsynced temporary file and a rename (:func:`write_text_atomic`).
"""
from __future__ import annotations

import errno
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import h5py
import numpy as np

__all__ = ["CheckpointError", "LoadedCheckpoint", "write_checkpoint", "read_checkpoint", "load_sound_checkpoint",
           "previous_path", "bad_path", "temporary_path", "is_checksummed", "remove_checkpoints", "write_text_atomic",
           "CHECKSUM_ATTR", "MANIFEST_ATTR"]

#: Attribute holding the SHA-256 digest (hex) of a dataset, and at the root of the root attributes.
CHECKSUM_ATTR = "sha256"
#: Root attribute listing the checkpoint's dataset names, one a line.
MANIFEST_ATTR = "datasets"
#: Root attributes every checkpoint must have.
REQUIRED_ATTRS = ("step", "t", "dt")


class CheckpointError(ValueError):
    """A checkpoint that cannot be trusted: unreadable, truncated, or failing a checksum."""


@dataclass
class LoadedCheckpoint:
    """The checkpoint a resume continues from."""

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any]
    path: Path
    verified: bool
    #: One line per newer checkpoint that was passed over, naming the file and what failed.
    problems: list[str] = field(default_factory=list)


def previous_path(path: str | Path) -> Path:
    """``checkpoint.prev.h5`` beside ``checkpoint.h5``: the checkpoint before the newest."""
    path = Path(path)
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def bad_path(path: str | Path) -> Path:
    """``checkpoint.bad.h5``: where a resume keeps a newest checkpoint that failed its checks."""
    path = Path(path)
    return path.with_name(f"{path.stem}.bad{path.suffix}")


def temporary_path(path: str | Path) -> Path:
    """The file a new checkpoint is written to before it replaces ``path``."""
    path = Path(path)
    return path.with_name(path.name + ".tmp")


# -- digests ------------------------------------------------------------------------------------

def _array_digest(arr: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and C-order bytes."""
    arr = np.asarray(arr)
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(np.ascontiguousarray(arr.reshape(-1)).view(np.uint8))
    return h.hexdigest()


def _attr_bytes(value: Any) -> bytes:
    """Canonical bytes of an attribute value as h5py returns it (str, or a NumPy scalar/array)."""
    if isinstance(value, str):
        return b"str:" + value.encode("utf-8", "surrogatepass")
    if isinstance(value, bytes):
        return b"bytes:" + value
    arr = np.asarray(value)
    return f"{arr.dtype.str}{arr.shape}:".encode() + np.ascontiguousarray(arr.reshape(-1)).view(np.uint8).tobytes()


def _attrs_digest(attrs: Mapping[str, Any]) -> str:
    """SHA-256 of the root attributes (names and values, by name), the digest itself excluded."""
    h = hashlib.sha256()
    for name in sorted((k for k in attrs if k != CHECKSUM_ATTR), key=str):
        h.update(str(name).encode("utf-8", "surrogatepass") + b"\0")
        data = _attr_bytes(attrs[name])
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


# -- writing ------------------------------------------------------------------------------------

def write_checkpoint(path: str | Path, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any]) -> None:
    """Write ``arrays`` (dataset path → array) and root ``attrs`` with their checksums to a
    temporary file, fsync it, then rotate it in as ``path`` (the newest becomes
    :func:`previous_path`). On any failure the temporary file is removed and the error raised;
    the checkpoints already on disk are untouched."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        _write_file(tmp, arrays, attrs)
        _fsync_file(tmp)
        _rotate(tmp, path)
    except BaseException:  # also a second Ctrl-C: never leave a partial file behind
        _remove_partial(tmp)
        raise


def _write_file(tmp: Path, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any]) -> None:
    """The checkpoint file itself: datasets with their digests, root attributes, manifest, digest."""
    root = {k: v for k, v in attrs.items() if k not in (CHECKSUM_ATTR, MANIFEST_ATTR)}
    root[MANIFEST_ATTR] = "\n".join(sorted(arrays))
    with h5py.File(tmp, "w") as f:
        for name, arr in arrays.items():
            arr = np.asarray(arr)
            ds = f.create_dataset(name, data=arr)
            ds.attrs[CHECKSUM_ATTR] = _array_digest(arr)
        for k, v in root.items():
            f.attrs[k] = v
        f.attrs[CHECKSUM_ATTR] = _attrs_digest(root)
        f.flush()


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def _rotate(tmp: Path, path: Path) -> None:
    """newest → previous, tmp → newest, then make the renames durable."""
    if path.exists():
        os.replace(path, previous_path(path))
    os.replace(tmp, path)
    _fsync_folder(path.parent)


def _fsync_folder(folder: Path) -> None:
    """fsync a directory so renames inside it survive a crash (skipped where the file system
    cannot fsync a directory)."""
    try:
        dfd = os.open(folder, os.O_RDONLY)
    except OSError as err:
        if err.errno in (errno.EACCES, errno.EPERM):
            return
        raise
    try:
        os.fsync(dfd)
    except OSError as err:
        if err.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBADF):
            raise
    finally:
        os.close(dfd)


def _remove_partial(path: Path) -> None:
    """Delete a partly written file; a failure to delete is left to the error being raised."""
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write a small text file (config.toml, summary.json, run.xdmf) through a fsynced temporary
    file and a rename, so the old content stays whole when the write fails; the temporary file
    is removed on failure."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        _remove_partial(tmp)
        raise


def remove_checkpoints(path: str | Path) -> None:
    """Delete ``path``, its previous checkpoint and a left-over temporary file (a new run in a
    folder being overwritten must never fall back to the old run's checkpoint)."""
    for p in (Path(path), previous_path(path), temporary_path(path)):
        p.unlink(missing_ok=True)


# -- reading ------------------------------------------------------------------------------------

def is_checksummed(path: str | Path) -> bool:
    """Whether ``path`` is an HDF5 file carrying turbagg checkpoint checksums (False for any
    other HDF5 file; CheckpointError when HDF5 cannot open it)."""
    try:
        with h5py.File(path, "r") as f:
            return CHECKSUM_ATTR in f.attrs and MANIFEST_ATTR in f.attrs
    except OSError as err:
        raise CheckpointError(f"{path}: not a readable HDF5 file ({_one_line(err)})") from None


def read_checkpoint(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays by dataset path, root attributes) of a checkpoint, after checking every
    checksum. Raises FileNotFoundError when there is no file and :class:`CheckpointError`
    naming the file and what failed when it is unreadable, truncated or corrupted. A checkpoint
    written before checksums existed is read unchecked (its attributes lack ``sha256``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: f.attrs[k] for k in f.attrs}
            arrays, digests = _read_datasets(f)
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as err:
        raise CheckpointError(f"{path}: not a readable HDF5 file ({_one_line(err)})") from None
    try:
        _check_attrs(path, attrs)
        if CHECKSUM_ATTR in attrs:
            _check_datasets(path, attrs, arrays, digests)
    except CheckpointError:
        raise
    except (TypeError, ValueError) as err:  # metadata damaged into values of the wrong kind
        raise CheckpointError(f"{path}: damaged attributes ({_one_line(err)})") from None
    return arrays, attrs


def _read_datasets(f: h5py.File) -> tuple[dict[str, np.ndarray], dict[str, str | None]]:
    """Every dataset's data and stored digest (None where it has none)."""
    arrays: dict[str, np.ndarray] = {}
    digests: dict[str, str | None] = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            arrays[name] = obj[...]
            digest = obj.attrs.get(CHECKSUM_ATTR)
            digests[name] = None if digest is None else str(digest)

    f.visititems(visit)
    return arrays, digests


def _check_attrs(path: Path, attrs: dict[str, Any]) -> None:
    """Root attributes: present, and matching their digest when the file has one."""
    if CHECKSUM_ATTR in attrs and str(attrs[CHECKSUM_ATTR]) != _attrs_digest(attrs):
        names = ", ".join(sorted(str(k) for k in attrs if k not in (CHECKSUM_ATTR, "config")))
        raise CheckpointError(f"{path}: the root attributes ({names}, config) fail their SHA-256 checksum "
                              "(the file is corrupted)")
    missing = [k for k in REQUIRED_ATTRS if k not in attrs]
    if missing:
        raise CheckpointError(f"{path}: attribute {', '.join(missing)} missing (not a turbagg checkpoint?)")


def _check_datasets(path: Path, attrs: dict[str, Any], arrays: dict[str, np.ndarray],
                    digests: dict[str, str | None]) -> None:
    """Datasets: exactly those of the manifest, each matching its digest."""
    listed = [n for n in str(attrs.get(MANIFEST_ATTR, "")).split("\n") if n]
    lost = sorted(set(listed) - set(arrays))
    if lost:
        raise CheckpointError(f"{path}: dataset {', '.join(lost)} missing")
    extra = sorted(set(arrays) - set(listed))
    if extra:
        raise CheckpointError(f"{path}: dataset {', '.join(extra)} not in the checkpoint's list")
    for name in listed:
        if digests[name] is None:
            raise CheckpointError(f"{path}: dataset {name} has no checksum")
        if digests[name] != _array_digest(arrays[name]):
            raise CheckpointError(f"{path}: dataset {name} fails its SHA-256 checksum (the file is corrupted)")


def load_sound_checkpoint(path: str | Path) -> LoadedCheckpoint:
    """The newest sound checkpoint of ``path`` and :func:`previous_path`: the newest when it
    passes its checks, else the previous one (with a line in ``problems`` saying why the newest
    was passed over). Raises :class:`CheckpointError` naming both files when neither is sound."""
    problems: list[str] = []
    for candidate in (Path(path), previous_path(path)):
        try:
            arrays, attrs = read_checkpoint(candidate)
        except FileNotFoundError:
            problems.append(f"{candidate}: missing")
            continue
        except CheckpointError as err:
            problems.append(str(err))
            continue
        return LoadedCheckpoint(arrays, attrs, candidate, CHECKSUM_ATTR in attrs, problems)
    raise CheckpointError("no sound checkpoint: " + "; ".join(problems))


def _one_line(err: BaseException) -> str:
    """An exception's message on one line (HDF5 messages carry newlines)."""
    return " ".join(str(err).split())
