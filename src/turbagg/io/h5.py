"""The run file ``run.h5``: timeseries, spectra and snapshots, appended as a run proceeds.

Layout (``docs/output.md``):

* root attributes ``config`` (resolved TOML), ``version``, ``git_hash``;
* group ``timeseries``: one 1-D dataset per quantity (3-vectors T×3), ``t`` first;
* group ``spectra``: ``t`` (T), ``k`` (K), ``e`` (T×K);
* group ``snapshots/<index>``: attribute ``t`` and one dataset per per-particle array.

Every dataset is chunked and resizable; each append is flushed, so a run killed between outputs
leaves a readable file. On resume, rows written after the checkpoint are dropped
(:meth:`RunWriter.truncate_after`) so the file continues exactly where the state does.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import h5py
import numpy as np

__all__ = ["RunWriter", "read_timeseries"]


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
        if append:
            if not self.path.is_file():
                raise FileNotFoundError(f"cannot resume: {self.path} does not exist")
            self._f = h5py.File(self.path, "a")
        else:
            self._f = h5py.File(self.path, "w", track_order=True)
        for k, v in attrs.items():
            self._f.attrs[k] = v
        self._ts = self._group("timeseries")
        self._f.flush()

    def _group(self, name: str) -> h5py.Group:
        """A top-level group that keeps its members in creation order."""
        if name in self._f:
            return self._f[name]
        return self._f.create_group(name, track_order=True)

    # -- timeseries -------------------------------------------------------------------------
    def append_timeseries(self, row: Mapping[str, float | np.ndarray]) -> None:
        """Append one sample; ``row`` must contain ``t``. New quantities get new datasets
        (``t`` is created first so it leads the group's order)."""
        if "t" not in row:
            raise KeyError("a timeseries row needs 't'")
        keys = ["t"] + [k for k in row if k != "t"]
        n = self._ts["t"].shape[0] if "t" in self._ts else 0
        for k in keys:
            val = np.asarray(row[k], dtype=np.float64)
            if k not in self._ts:
                self._ts.create_dataset(k, shape=(n,) + val.shape, maxshape=(None,) + val.shape,
                                        dtype=np.float64, chunks=(256,) + val.shape, fillvalue=np.nan)
            ds = self._ts[k]
            if ds.shape[1:] != val.shape:
                raise ValueError(f"timeseries/{k}: shape {val.shape} differs from {ds.shape[1:]}")
            ds.resize(n + 1, axis=0)
            ds[n] = val
        self._f.flush()

    # -- spectra ----------------------------------------------------------------------------
    def append_spectrum(self, t: float, k: np.ndarray, e: np.ndarray) -> None:
        """Append one shell spectrum e(k) at time t (k fixed for the run)."""
        g = self._group("spectra")
        k = np.asarray(k, dtype=np.float64)
        if "k" not in g:
            g.create_dataset("k", data=k)
            g.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(64,))
            g.create_dataset("e", shape=(0, k.size), maxshape=(None, k.size), dtype=np.float64,
                             chunks=(16, k.size))
        elif g["k"].shape != k.shape or not np.array_equal(g["k"][...], k):
            raise ValueError("spectra/k differs from the run's wavenumbers")
        n = g["t"].shape[0]
        g["t"].resize(n + 1, axis=0)
        g["t"][n] = t
        g["e"].resize(n + 1, axis=0)
        g["e"][n] = np.asarray(e, dtype=np.float64)
        self._f.flush()

    # -- snapshots --------------------------------------------------------------------------
    def write_snapshot(self, t: float, arrays: Mapping[str, np.ndarray]) -> str:
        """Write ``snapshots/<index>`` (index = number of snapshots so far, zero-padded)."""
        g = self._group("snapshots")
        name = f"{len(g):06d}"
        s = g.create_group(name)
        s.attrs["t"] = float(t)
        for k, v in arrays.items():
            s.create_dataset(k, data=np.asarray(v))
        self._f.flush()
        return name

    # -- resume -----------------------------------------------------------------------------
    def truncate_after(self, t: float, tol: float = 1e-9) -> None:
        """Drop every timeseries row, spectrum and snapshot later than ``t`` (+tol)."""
        if "t" in self._ts:
            keep = int(np.count_nonzero(self._ts["t"][...] <= t + tol))
            for ds in self._ts.values():
                ds.resize(keep, axis=0)
        if "spectra" in self._f and "t" in self._f["spectra"]:
            g = self._f["spectra"]
            keep = int(np.count_nonzero(g["t"][...] <= t + tol))
            g["t"].resize(keep, axis=0)
            g["e"].resize(keep, axis=0)
        if "snapshots" in self._f:
            g = self._f["snapshots"]
            for name in list(g):
                if g[name].attrs["t"] > t + tol:
                    del g[name]
        self._f.flush()

    def set_attrs(self, attrs: Mapping[str, str]) -> None:
        for k, v in attrs.items():
            self._f.attrs[k] = v
        self._f.flush()

    def close(self) -> None:
        if self._f.id.valid:
            self._f.close()

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """All timeseries datasets of a run file, by name."""
    with h5py.File(path, "r") as f:
        return {k: ds[...] for k, ds in f["timeseries"].items()}
