"""Checkpoints: everything needed to continue a run bit-for-bit (design rule 7).

A checkpoint is one HDF5 file whose datasets are named by path (``fluid/u_hat``,
``fluid/rhs_prev``, ``particles/x``, ...) and whose root attributes hold scalars (step counter,
time, Δt, FFT plan wisdom, RNG state) plus the provenance of :mod:`turbagg.io.provenance`.
It is written to a temporary file in the same folder, fsynced, then moved over the old one with
``os.replace``, so a crash mid-write leaves the previous checkpoint intact.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import h5py
import numpy as np

__all__ = ["write_checkpoint", "read_checkpoint"]


def write_checkpoint(path: str | Path, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any]) -> None:
    """Atomically write ``arrays`` (dataset path → array) and root ``attrs`` to ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        for name, arr in arrays.items():
            f.create_dataset(name, data=np.asarray(arr))
        f.flush()
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def read_checkpoint(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays by dataset path, root attributes) of a checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    arrays: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        attrs = {k: f.attrs[k] for k in f.attrs}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                arrays[name] = obj[...]

        f.visititems(visit)
    return arrays, attrs
