"""Drivers of ``turbagg analyze``: read snapshots from a run directory (or an external particle
file), run :func:`turbagg.analysis.analyze_snapshot` on each, and store ``analysis.h5``.

Kept apart from :mod:`turbagg.analysis` (pure functions) because it does file I/O.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from turbagg.analysis import analyze_snapshot, write_analysis
from turbagg.analysis.external import TOUCH_RTOL, infer_contacts, read_particles_csv, read_particles_hdf5
from turbagg.analysis.snapshot import NOTES
from turbagg.config import ConfigError
from turbagg.fluid.grid import BOX_LENGTH

__all__ = ["analyze_run", "analyze_file", "summary_json"]

def analyze_run(run_dir: str | Path) -> tuple[list[dict], Path]:
    """Analyse every snapshot of ``run_dir/run.h5``; write ``run_dir/analysis.h5``."""
    run_dir = Path(run_dir)
    path = run_dir / "run.h5"
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a run directory (no run.h5)")
    results, names = [], []
    with h5py.File(path, "r") as f:
        config = f.attrs.get("config", "")
        if "snapshots" not in f or len(f["snapshots"]) == 0:
            raise ConfigError(f"{path} holds no particle snapshots (a fluid-only run?): nothing to analyse")
        for name, g in f["snapshots"].items():
            def opt(key):
                return g[key][...] if key in g else None

            results.append(analyze_snapshot(
                g["x"][...], g["radius"][...], g["contacts"][...].reshape(-1, 2), BOX_LENGTH,
                v=opt("v"), u=opt("u_fluid"), strain_rate=opt("strain_rate"), t=float(g.attrs["t"]),
            ))
            names.append(name)
    out = write_analysis(run_dir / "analysis.h5", results, names=names,
                         attrs={"config": config, "source": str(path)})
    return results, out


def analyze_file(path: str | Path, box_length: float, tolerance: float = 0.0,
                 out: str | Path | None = None, *, rel_tolerance: float = TOUCH_RTOL) -> tuple[list[dict], Path]:
    """Analyse an external particle file (CSV or HDF5 with x, y, z, radius, ...); contacts are
    inferred from touching, distance ≤ (r_i + r_j)(1 + rel_tolerance) + tolerance (periodic minimum
    image; :func:`turbagg.analysis.infer_contacts`, whose default ``rel_tolerance`` makes exactly
    touching spheres touch)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no such file: {path}")
    if not box_length > 0:
        raise ConfigError("--box must be > 0")
    data = read_particles_csv(path) if path.suffix.lower() == ".csv" else read_particles_hdf5(path)
    if data.radius is None:
        raise ConfigError(f"{path}: a radius column is needed to infer contacts")
    radius = np.broadcast_to(np.asarray(data.radius, dtype=float), (data.x.shape[0],))
    contacts = infer_contacts(data.x, radius, box_length, tolerance, rel_tolerance)
    res = analyze_snapshot(data.x, radius, contacts, box_length, v=data.v, u=data.u,
                           strain_rate=data.strain_rate)
    out = Path(out) if out else path.with_name(path.stem + ".analysis.h5")
    write_analysis(out, [res], names=["000000"], attrs={"source": str(path), "box_length": box_length,
                                                         "tolerance": tolerance, "rel_tolerance": rel_tolerance})
    return [res], out


#: Per-snapshot lists of the ``--json`` record added to the original keys (t, n_agglomerates, mean_n,
#: rgyr_weighted, d_f, k_f, d_f_reason, which keep their names).
SUMMARY_ADDED = ("n_spanning", "mean_n_all", "rgyr_weighted_all", "phi_slope", "phi_slope_binned")


def summary_json(results: list[dict], *, tolerance: float | None = None,
                 rel_tolerance: float | None = None) -> dict:
    """The ``--json`` record of ``turbagg analyze`` (keys in docs/analysis.md).

    Per snapshot: t, n_agglomerates, n_spanning, mean_n and rgyr_weighted (box-spanning agglomerates
    left out), mean_n_all and rgyr_weighted_all (kept), d_f, k_f, d_f_reason, phi_slope (eq. 29,
    derived from d_f: = d_f − 3), phi_slope_binned (Fig. 7a bin means). Last snapshot, per
    agglomerate: sizes, r_gyr, spanning. ``notes`` says what the measures mean; ``phi_slope_derived_from``
    is "d_f". ``tolerance`` / ``rel_tolerance``: the contact inference of an external file (omitted
    for a run).
    """
    last = results[-1]

    def num(v):
        return None if v is None or (isinstance(v, float) and not np.isfinite(v)) else float(v)

    per = last["agglomerates"]
    out = {
        "t": [num(r.get("t")) for r in results],
        "n_agglomerates": [int(r["n_agglomerates"]) for r in results],
        "mean_n": [num(r["mean_n"]) for r in results],
        "rgyr_weighted": [num(r["rgyr_weighted"]) for r in results],
        "d_f": [num(r["d_f"]) for r in results],
        "k_f": [num(r["k_f"]) for r in results],
        "d_f_reason": [r.get("d_f_reason", "") for r in results],
        "sizes": [int(n) for n in np.asarray(per["n"])],
        "r_gyr": [float(x) for x in np.asarray(per["r_gyr"])],
    }
    out.update({k: [num(r.get(k)) for r in results] for k in SUMMARY_ADDED})
    out["n_spanning"] = [int(r["n_spanning"]) for r in results]
    out["spanning"] = [bool(b) for b in np.asarray(per["spanning"])]
    out["phi_slope_derived_from"] = "d_f"
    out["notes"] = {k: NOTES[k] for k in ("mean_n", "rgyr_weighted", "phi_slope", "phi_slope_binned")}
    if tolerance is not None:
        out["tolerance"] = float(tolerance)
    if rel_tolerance is not None:
        out["rel_tolerance"] = float(rel_tolerance)
    return out
