"""The run file ``run.h5``: timeseries, spectra and snapshots, appended as a run proceeds.

Layout (``docs/output.md``):

* root attributes ``config`` (resolved TOML), ``version``, ``git_hash``;
* group ``timeseries``: one 1-D dataset per quantity (3-vectors T×3), ``t`` first;
* group ``spectra``: ``t`` (T), ``k`` (K), ``e`` (T×K);
* group ``snapshots/<index>``: attribute ``t`` and one dataset per per-particle array.

Every dataset is chunked and resizable. The file is opened for each write and closed right
after, so between outputs it is always complete and closed: another process can read a live
run (``turbagg plot`` while it runs), and a run killed at any moment leaves a readable file.
A write that fails (a full disk) is undone before the error is raised: the rows of a
timeseries append are cut back to their common length, a partial snapshot or field group is
deleted. On resume, rows written after the checkpoint are dropped
(:meth:`RunWriter.truncate_after`, which also drops a partial group a failed undo left) so the
file continues exactly where the state does.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import h5py
import numpy as np

__all__ = ["RunWriter", "read_timeseries"]


def writable(path, mode: str, **kwargs) -> h5py.File:
    """An output file opened for writing without HDF5's file lock: another program that holds
    it open to read (h5py, ParaView) while a run writes must not stop the run (with the lock,
    the write fails with "Resource temporarily unavailable"). The run opens its files per
    write, so such a reader sees every sample written before it opened the file, and may see
    the one being written in part."""
    return h5py.File(path, mode, locking=False, **kwargs)


class RunWriter:
    """Append-only writer of ``run.h5``.

    Parameters
    ----------
    path : output file.
    attrs : provenance attributes written at the root (:func:`turbagg.io.provenance.provenance_attrs`).
    append : continue an existing file (resume) instead of creating a new one.
    """

    def __init__(self, path: str | Path, attrs: Mapping[str, str], append: bool = False):
        self.path = Path(path)
        if append and not self.path.is_file():
            raise FileNotFoundError(f"cannot resume: {self.path} does not exist")
        with writable(self.path, "a" if append else "w", track_order=True) as f:
            for k, v in attrs.items():
                f.attrs[k] = v
            _group(f, "timeseries")

    def _open(self) -> h5py.File:
        return writable(self.path, "a")

    # -- timeseries -------------------------------------------------------------------------
    def append_timeseries(self, row: Mapping[str, float | np.ndarray]) -> None:
        """Append one sample; ``row`` must contain ``t``. New quantities get new datasets
        (``t`` is created first so it leads the group's order)."""
        if "t" not in row:
            raise KeyError("a timeseries row needs 't'")
        keys = ["t"] + [k for k in row if k != "t"]
        with self._open() as f:
            ts = _group(f, "timeseries")
            n = ts["t"].shape[0] if "t" in ts else 0
            try:
                for k in keys:
                    val = np.asarray(row[k], dtype=np.float64)
                    if k not in ts:
                        ts.create_dataset(k, shape=(n,) + val.shape, maxshape=(None,) + val.shape,
                                          dtype=np.float64, chunks=(256,) + val.shape, fillvalue=np.nan)
                    ds = ts[k]
                    if ds.shape[1:] != val.shape:
                        raise ValueError(f"timeseries/{k}: shape {val.shape} differs from {ds.shape[1:]}")
                    ds.resize(n + 1, axis=0)
                    ds[n] = val
            except BaseException:
                _undo(lambda: _cut_rows(ts.values(), n))
                raise

    # -- spectra ----------------------------------------------------------------------------
    def append_spectrum(self, t: float, k: np.ndarray, e: np.ndarray) -> None:
        """Append one shell spectrum e(k) at time t (k fixed for the run)."""
        k = np.asarray(k, dtype=np.float64)
        with self._open() as f:
            g = _group(f, "spectra")
            if "k" not in g:
                g.create_dataset("k", data=k)
                g.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(64,))
                g.create_dataset("e", shape=(0, k.size), maxshape=(None, k.size), dtype=np.float64,
                                 chunks=(16, k.size))
            elif g["k"].shape != k.shape or not np.array_equal(g["k"][...], k):
                raise ValueError("spectra/k differs from the run's wavenumbers")
            n = g["t"].shape[0]
            try:
                g["t"].resize(n + 1, axis=0)
                g["t"][n] = t
                g["e"].resize(n + 1, axis=0)
                g["e"][n] = np.asarray(e, dtype=np.float64)
            except BaseException:
                _undo(lambda: _cut_rows((g["t"], g["e"]), n))
                raise

    # -- snapshots --------------------------------------------------------------------------
    def write_snapshot(self, t: float, arrays: Mapping[str, np.ndarray]) -> str:
        """Write ``snapshots/<index>`` (index = number of snapshots so far, zero-padded)."""
        with self._open() as f:
            g = _group(f, "snapshots")
            name = f"{len(g):06d}"
            try:
                s = g.create_group(name)
                s.attrs["t"] = float(t)
                for k, v in arrays.items():
                    s.create_dataset(k, data=np.asarray(v))
            except BaseException:
                _undo(lambda: _delete(g, name))
                raise
        return name

    # -- resume -----------------------------------------------------------------------------
    def truncate_after(self, t: float, tol: float = 1e-9) -> None:
        """Drop every timeseries row, spectrum and snapshot later than ``t`` (+tol)."""
        with self._open() as f:
            ts = _group(f, "timeseries")
            if "t" in ts:
                _cut_rows(ts.values(), int(np.count_nonzero(ts["t"][...] <= t + tol)))
            if "spectra" in f and "t" in f["spectra"]:
                g = f["spectra"]
                _cut_rows((g["t"], g["e"]), int(np.count_nonzero(g["t"][...] <= t + tol)))
            if "snapshots" in f:
                _drop_groups_after(f["snapshots"], t + tol)


def _group(f: h5py.File, name: str) -> h5py.Group:
    """A top-level group that keeps its members in creation order."""
    if name in f:
        return f[name]
    return f.create_group(name, track_order=True)


def _cut_rows(datasets, keep: int) -> None:
    """Shorten every dataset to at most ``keep`` rows (never lengthens one)."""
    datasets = list(datasets)
    keep = min([keep] + [ds.shape[0] for ds in datasets])
    for ds in datasets:
        ds.resize(keep, axis=0)


def _delete(group: h5py.Group, name: str) -> None:
    if name in group:
        del group[name]


def _drop_groups_after(group: h5py.Group, t: float) -> None:
    """Delete the members later than ``t``, and any partial one (without its ``t``)."""
    for name in list(group):
        if "t" not in group[name].attrs or group[name].attrs["t"] > t:
            del group[name]


def _undo(action) -> None:
    """Undo a failed write as far as the file still allows; the original error is the one
    raised, and a resume's :meth:`RunWriter.truncate_after` repairs what an undo could not."""
    try:
        action()
    except Exception:
        pass


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """All timeseries datasets of a run file, by name."""
    with h5py.File(path, "r") as f:
        return {k: ds[...] for k, ds in f["timeseries"].items()}


#: Axis order of the fields of ``fields.h5`` (attribute ``layout`` of each ``u``).
FIELD_LAYOUT = "z, y, x, component"


def _relayout(fields) -> None:
    """Rewrite the fields of a file written before :data:`FIELD_LAYOUT` (no ``layout`` attribute:
    ``u[i, j, k, c]``) in that layout, so that a run resumed into an older file holds one layout."""
    for g in fields.values():
        u = g.get("u")
        if u is None or "layout" in u.attrs:
            continue
        data = np.ascontiguousarray(np.transpose(u[()], (2, 1, 0, 3)))
        del g["u"]
        g.create_dataset("u", data=data).attrs["layout"] = FIELD_LAYOUT


class FieldWriter:
    """``fields.h5``: the fluid velocity on the grid at chosen times, for visualisation
    (``fields/<index>/u`` as (N, N, N, 3) float32 in the order of XDMF and VTK, x fastest:
    ``u[k, j, i, c]`` is component c of the velocity at the node (x, y, z) = (i, j, k)·2π/N;
    attribute ``t``), opened per write like :class:`RunWriter`. Described for ParaView by
    ``run.xdmf``."""

    def __init__(self, path: str | Path, attrs: Mapping[str, str], append: bool = False):
        self.path = Path(path)
        with writable(self.path, "a" if append and self.path.is_file() else "w", track_order=True) as f:
            for k, v in attrs.items():
                f.attrs[k] = v
            _relayout(_group(f, "fields"))


    def write(self, t: float, u: np.ndarray) -> str:
        """Store the physical velocity ``u`` (3, N, N, N) at time ``t``."""
        with writable(self.path, "a") as f:
            g = _group(f, "fields")
            name = f"{len(g):06d}"
            try:
                s = g.create_group(name)
                s.attrs["t"] = float(t)
                # (3, N_x, N_y, N_z) → (N_z, N_y, N_x, 3): the slowest axis of an XDMF 3DCoRectMesh is z
                ds = s.create_dataset("u", data=np.ascontiguousarray(np.transpose(u, (3, 2, 1, 0)), dtype=np.float32))
                ds.attrs["layout"] = FIELD_LAYOUT
            except BaseException:
                _undo(lambda: _delete(g, name))
                raise
        return name

    def truncate_after(self, t: float, tol: float = 1e-9) -> None:
        """Drop every field later than ``t`` (+tol), and a partial one."""
        with writable(self.path, "a") as f:
            _drop_groups_after(_group(f, "fields"), t + tol)
