"""Kept results of a study: the small part of each finished run, in a folder of its own that
outlives the study folder (``turbagg study NAME --keep DIR``), and the way back into a study.

A study folder holds gigabytes (snapshots, fields, checkpoints) and lives outside the
checkout; when it is lost, the runs it held are lost with it. The kept copy of a finished run
holds what the comparisons and the series figures read (examples/reproduction_*.py,
``turbagg plot``) and what later runs start from:

- every finished run: ``config.toml``, ``summary.json``, ``analysis.h5`` (the agglomerate
  measures of every snapshot) and ``run.h5`` without its snapshots (timeseries and spectra;
  the attribute ``kept`` says what was left out);
- a finished run without particles (a spin-up that other runs start from): also
  ``checkpoint.h5`` with the final velocity field ``fluid/u_hat`` alone (compressed; the bits
  of the run's own) and its FFT plans (``fft/wisdom*``), which is all ``fluid.init`` reads, so
  a run started later from the kept spin-up starts from the same turbulence as the runs kept
  with it.

The kept tree mirrors the study folder (``DIR/case2-two-way``, ``DIR/seed-2/...``).
:func:`restore` copies each kept run into the study folder where that folder holds no run yet;
the study then sees it finished and analysed, and runs only what is missing.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["keep_run", "restore", "KEPT_FILES"]

#: Files of a run that are kept as they are.
KEPT_FILES = ("config.toml", "summary.json", "analysis.h5")
#: The groups of run.h5 a kept copy leaves out.
LEFT_OUT = ("snapshots",)


def keep_run(run_dir: str | Path, dest: str | Path) -> Path:
    """Write the kept copy of the finished run ``run_dir`` to ``dest`` (replacing an older one)."""
    import h5py

    from turbagg.run.study import finished, has_particles

    run_dir, dest = Path(run_dir), Path(dest)
    if not finished(run_dir):
        raise ValueError(f"{run_dir}: only finished runs are kept")
    tmp = dest.with_name(dest.name + ".keeping")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    with h5py.File(run_dir / "run.h5", "r") as src, h5py.File(tmp / "run.h5", "w") as out:
        for k, v in src.attrs.items():
            out.attrs[k] = v
        out.attrs["kept"] = "without " + ", ".join(LEFT_OUT)
        for name in src:
            if name not in LEFT_OUT:
                src.copy(name, out)
    for name in KEPT_FILES:
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, tmp / name)
    if not has_particles(run_dir):
        _keep_final_field(run_dir / "checkpoint.h5", tmp / "checkpoint.h5")
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(tmp, dest)
    return dest


def _keep_final_field(checkpoint: Path, dest: Path) -> None:
    """The final ``fluid/u_hat`` of a checked checkpoint, compressed, with its attributes."""
    import h5py

    from turbagg.io.checkpoint import read_checkpoint

    from turbagg.run.fluid import WISDOM_KEYS

    arrays, attrs = read_checkpoint(checkpoint)
    with h5py.File(dest, "w") as f:
        f.create_dataset("fluid/u_hat", data=arrays["fluid/u_hat"], compression="gzip", shuffle=True)
        for k in WISDOM_KEYS:  # the FFT plans, which the runs started from it plan with
            if k in arrays:
                f.create_dataset(k, data=arrays[k])
        for k in ("t", "step", "dt", "version"):
            if k in attrs:
                f.attrs[k] = attrs[k]
        f.attrs["kept"] = "fluid/u_hat of the run's final checkpoint"


def restore(kept: str | Path, out: str | Path) -> list[Path]:
    """Copy every kept run of ``kept`` into the study folder ``out`` where its folder holds no
    run yet; returns the run folders restored. Their analysis.h5 is marked newer than their
    run.h5 (a checkout does not keep file times), so the study does not analyse them again."""
    kept, out = Path(kept), Path(out)
    restored = []
    if not kept.is_dir():
        return restored
    for summary in sorted(kept.rglob("summary.json")):
        src = summary.parent
        if src.name.endswith(".keeping"):
            continue
        target = out / src.relative_to(kept)
        if (target / "run.h5").exists() or (target / "config.toml").exists():
            continue
        shutil.copytree(src, target, dirs_exist_ok=True)
        if (target / "analysis.h5").is_file():
            t = (target / "run.h5").stat().st_mtime + 1.0
            os.utime(target / "analysis.h5", (t, t))
        restored.append(target)
    return restored

