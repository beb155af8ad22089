"""``analysis.h5``: the results of :func:`~turbagg.analysis.snapshot.analyze_snapshot` over a run.

Layout (format ``turbagg-analysis``, version 2; documented in docs/analysis.md)::

    /                       attrs: format, format_version, turbagg_version, last_snapshot, + caller's attrs
    /timeseries/            one 1-D dataset per scalar over the analysed snapshots, `t` first;
                            None stored as NaN; d_f_reason, phi_fit_reason, phi_binned_fit_reason
                            (strings, "" = fitted); snapshot (names of the snapshot groups, same
                            order). Dataset attributes: ``description`` where the name cannot say
                            it (snapshot.NOTES), ``derived_from`` (phi_slope: "d_f")
    /snapshots/<name>/      attrs t; one group per distribution (size_bins, rgyr_bins, phi_bins,
                            moment_slip_bins, moment_strain_bins; absent when None) holding its arrays
    /snapshots/<name>/agglomerates/   per-agglomerate table (n, centroid, r_gyr, r_gyr_over_rp, phi,
                            spanning, [mu_slip], [mu_strain]) and largest, agglomerate_id (N,);
                            written for the last snapshot, or for all with tables="all"

The file is written to a temporary name, flushed to disk and moved into place.

Version 2 leaves box-spanning agglomerates out of mean_n, rgyr_weighted, rgyr_eq27, rgyr_bins and
phi_bins and adds their ``*_all`` twins. In a version-1 file those three scalars included them:
:func:`read_analysis` returns them under the ``*_all`` names, so that no reader takes them for the
version-2 measures (rgyr_bins and phi_bins of a version-1 file include them too).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .snapshot import (
    DERIVED_FROM,
    DISTRIBUTION_KEYS,
    NOTES,
    REASON_KEYS,
    SCALAR_KEYS,
    SPANNING_EXCLUDED,
    TABLE_KEYS,
)

FORMAT = "turbagg-analysis"
FORMAT_VERSION = 2


def _version() -> str:
    try:
        from turbagg import __version__

        return __version__
    except Exception:  # pragma: no cover - only without an installed package
        return "unknown"


def write_analysis(path, results, *, names=None, attrs=None, tables: str = "last") -> Path:
    """Write a sequence of analyze_snapshot results (in time order) to ``path``.

    ``names``: snapshot group names (default: each result's ``"snapshot"`` key if present, else
    "0", "1", …). ``attrs``: extra root attributes (e.g. ``config`` TOML text, ``source`` run file,
    analysis parameters). ``tables``: "last" or "all" snapshots get the per-agglomerate table.
    """
    import h5py

    if tables not in ("last", "all"):
        raise ValueError(f"tables must be 'last' or 'all', got {tables!r}")
    results = list(results)
    if names is None:
        names = [str(r.get("snapshot", i)) for i, r in enumerate(results)]
    names = [str(n) for n in names]
    if len(names) != len(results) or len(set(names)) != len(names):
        raise ValueError("names must be unique, one per result")
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    str_dt = h5py.string_dtype()
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["turbagg_version"] = _version()
        f.attrs["last_snapshot"] = names[-1] if names else ""
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
        ts = f.create_group("timeseries")
        for k in SCALAR_KEYS:
            ts[k] = np.array([np.nan if r.get(k) is None else float(r[k]) for r in results], dtype=float)
            if k in NOTES:
                ts[k].attrs["description"] = NOTES[k]
            if k in DERIVED_FROM:
                ts[k].attrs["derived_from"] = DERIVED_FROM[k]
        for k in REASON_KEYS:
            ts.create_dataset(k, data=[str(r.get(k) or "") for r in results], dtype=str_dt)
        ts.create_dataset("snapshot", data=names, dtype=str_dt)
        sg = f.create_group("snapshots")
        for i, (name, r) in enumerate(zip(names, results)):
            g = sg.create_group(name)
            g.attrs["t"] = np.nan if r.get("t") is None else float(r["t"])
            for k in DISTRIBUTION_KEYS:
                d = r.get(k)
                if d is None:
                    continue
                dg = g.create_group(k)
                for col, arr in d.items():
                    dg[col] = np.asarray(arr)
            if tables == "all" or i == len(results) - 1:
                tg = g.create_group("agglomerates")
                table = r["agglomerates"]
                for col in TABLE_KEYS:
                    if table.get(col) is not None:
                        tg[col] = np.asarray(table[col])
                tg["largest"] = np.asarray(r["largest"], dtype=np.int64)
                tg["agglomerate_id"] = np.asarray(r["agglomerate_id"], dtype=np.int64)
        f.flush()
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_analysis(path) -> dict:
    """Read ``analysis.h5`` back into nested dicts mirroring the layout:
    {"attrs", "timeseries": {name: array}, "descriptions": {name: str}, "snapshots": {name: {"t",
    <distribution>: {..}, "agglomerates": {..}}}, "last_snapshot"}. Reason strings come back as lists
    of str. A version-1 file's mean_n, rgyr_weighted and rgyr_eq27, which included box-spanning
    agglomerates, come back as mean_n_all, rgyr_weighted_all and rgyr_eq27_all."""
    import h5py

    def str_list(ds):
        return [s.decode() if isinstance(s, bytes) else str(s) for s in ds[()]]

    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path} is not a {FORMAT} file (format={f.attrs.get('format')!r})")
        out = {"attrs": {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}}
        ts, desc = {}, {}
        for k, ds in f["timeseries"].items():
            ts[k] = str_list(ds) if ds.dtype.kind in "OS" else np.asarray(ds[()])
            if "description" in ds.attrs:
                d = ds.attrs["description"]
                desc[k] = d.decode() if isinstance(d, bytes) else str(d)
        if int(f.attrs.get("format_version", 1)) < 2:
            for k in SPANNING_EXCLUDED:
                if k in ts:
                    ts[f"{k}_all"] = ts.pop(k)
        out["timeseries"] = ts
        out["descriptions"] = desc
        snaps = {}
        for name in ts["snapshot"]:
            g = f["snapshots"][name]
            s = {"t": float(g.attrs["t"])}
            for k, sub in g.items():
                s[k] = {col: np.asarray(sub[col][()]) for col in sub}
            snaps[name] = s
        out["snapshots"] = snaps
        out["last_snapshot"] = out["attrs"].get("last_snapshot", "")
    return out
