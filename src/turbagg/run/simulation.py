"""Own the main loop of a run: a composition of parts (:mod:`turbagg.run.compose`) advanced
and written on their schedules.

A run directory holds ``config.toml`` (the resolved config), ``run.h5`` (timeseries, spectra,
snapshots; :mod:`turbagg.io.h5`), ``checkpoint.h5`` and ``checkpoint.prev.h5``
(:mod:`turbagg.io.checkpoint`) and ``summary.json``. The loop advances whole outer (fluid)
steps; the time is always ``t = step · dt`` (never accumulated), so schedules and restarts are
exact.

Interrupts: SIGINT (Ctrl-C) only sets a flag; the loop finishes the step in progress, writes a
checkpoint and returns, so an interrupted run resumes bit-for-bit with ``turbagg run --resume``.

Resume continues from the newest checkpoint that passes its checksums; when the newest fails,
a line on stderr says why, the run continues from ``checkpoint.prev.h5`` and the failed file is
kept as ``checkpoint.bad.h5``. Every write goes through :meth:`Simulation._writing`: a write that
fails (a full disk, any OSError), or that would leave less than :data:`SPACE_MARGIN` bytes free,
stops the run with :class:`OutputError`, naming the file and what is kept.

On R MPI ranks (:mod:`turbagg.run.ranks`) every rank runs this loop and takes part in the
gathers of the outputs and checkpoints; the root rank alone writes the files, which are those
of a serial run (the whole grid), and shows the progress bar. A failed write stops every rank
with the same error, and a stop request stops them at the same step.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from turbagg.config import ConfigError, RunConfig, config_from_toml_text, to_toml
from turbagg.io.checkpoint import (CheckpointError, bad_path, load_sound_checkpoint,
                                   remove_checkpoints, write_checkpoint, write_text_atomic)
from turbagg.io.h5 import FieldWriter, RunWriter, read_timeseries
from turbagg.io.xdmf import write_xdmf
from turbagg.io.provenance import provenance_attrs
from turbagg.io.schedule import StepSchedule, WallSchedule, steps_for
from turbagg.run.compose import compose
from turbagg.run.ranks import Ranks

__all__ = ["Simulation", "RunError", "OutputError", "RESUMABLE_KEYS", "SPACE_MARGIN"]

#: Config keys a resume may change: the end time, the output schedules and the backend (the
#: checkpoint's arrays are NumPy whichever backend wrote them). Anything else would make the
#: continued run a different run.
RESUMABLE_KEYS = ("time.t_end", "output.", "run.backend")
#: Checkpoint arrays that a resume on MPI ranks keeps on the root, which reads them: the root
#: sends each rank its block of the grid and the particles its slab holds.
ROOT_HELD = ("fluid/", "particles/")


#: Free bytes a write must leave on the disk of the run folder. Stopping cleanly before the disk
#: is full keeps HDF5 from failing half-way through a write.
SPACE_MARGIN = 8 * 2**20


class RunError(RuntimeError):
    """A run stopped on a physical or numerical failure (non-finite field, CFL too large)."""


class OutputError(RuntimeError):
    """A run stopped because an output could not be written (full disk, any OSError)."""


@dataclass(frozen=True)
class _GoodCheckpoint:
    """The checkpoint a failed run can continue from: one this run wrote or verified."""

    path: Path
    t: float
    verified: bool = True


@dataclass
class _Clock:
    wall_start: float = field(default_factory=time.perf_counter)
    steps: int = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.wall_start


class Simulation:
    """One run: config → solver state → outputs in ``out_dir``.

    Use :meth:`from_case` or :meth:`create` for a new run and :meth:`resume` to continue one;
    then :meth:`run`. :meth:`add_callback` calls a function of the simulation on a schedule of
    simulated time. :meth:`fluid_statistics`, :meth:`fluid_velocity`, :meth:`spectrum`,
    :meth:`particles` and :meth:`agglomerates` read the state (copies); :meth:`part` gives the
    fluid, particle and coupling parts themselves::

        sim = turbagg.Simulation.from_case("demo", set={"time.t_end": 2})
        sim.add_callback(lambda s: print(s.t, s.agglomerates()["n_agglomerates"]), every=0.5)
        sim.run()
    """

    def __init__(self, cfg: RunConfig, out_dir: Path, *, checkpoint: dict[str, np.ndarray] | None = None,
                 step: int = 0, append: bool = False, wall_before: float = 0.0, progress: bool | None = None,
                 resumed_from: _GoodCheckpoint | None = None):
        self.cfg = cfg
        self.out = Path(out_dir)
        self._last_good = resumed_from
        self.dt = cfg.fluid.dt
        self.n_end = steps_for(cfg.time.t_end, self.dt)
        self.step = step
        self.append = append
        self.wall_before = wall_before
        self.progress = cfg.output.progress if progress is None else progress
        self._stop_requested = False
        self._callbacks: list[tuple[StepSchedule, Callable[["Simulation"], None]]] = []
        self._target = self.n_end
        run = compose(cfg, checkpoint)
        self.parts, self._driver = run.parts, run.driver
        self.ranks = Ranks(run.backend.comm)
        if not self.ranks.root:
            self.progress = progress = False
        for part in self.parts:
            if checkpoint is None:
                part.start(progress)
            else:
                part.restore(checkpoint, step)
        self._at_step()

    def part(self, name: str):
        """The part called ``name`` ("fluid", "particles", "coupling") of this run, its state
        settled (:meth:`turbagg.run.part.Part.settle`) so that it may be read."""
        self._settle()
        for part in self.parts:
            if part.name == name:
                return part
        raise KeyError(f"this run has no {name!r} part (it has {', '.join(p.name for p in self.parts)})")

    @property
    def t(self) -> float:
        """Simulated time, step · dt (never accumulated)."""
        return self.step * self.dt

    # -- state, for scripts and callbacks (copies; reading never changes the run) -------------
    def fluid_statistics(self) -> dict[str, float]:
        """The fluid's diagnostics now, as in ``run.h5`` timeseries (q = ½⟨|u|²⟩, ε = 2ν⟨s_ij s_ij⟩,
        u0, ℓ0, λ, η, Re_λ, T_ℓ, …; docs/output.md), plus the CFL number."""
        return {k: float(v) for k, v in self.part("fluid").sample().items() if np.ndim(v) == 0}

    def fluid_velocity(self) -> np.ndarray:
        """The fluid velocity u(x) on the grid now, shape (3, n, n, n), in box units (x_j = j·2π/n)
        (on MPI ranks on rank 0; None on the others)."""
        u = self.part("fluid").velocity_field()
        return None if u is None else np.array(u)

    def spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        """(k, e(k)): the shell spectrum now, k = 0 … round(√3 n/2), with Σ_k e(k) = q."""
        k, e = self.part("fluid").spectrum()
        return np.array(k), np.array(e)

    def particles(self) -> dict[str, np.ndarray]:
        """The particles now, as a snapshot of ``run.h5`` stores them: x (N, 3) centres, v, omega,
        radius, contacts (M, 2) bonded pairs, and in a coupled run u_fluid and strain_rate at the
        particles and agglomerate_id (on MPI ranks on rank 0; None on the others)."""
        out: dict[str, np.ndarray] = {}
        for name in ("particles", "coupling"):
            if any(p.name == name for p in self.parts):
                out.update(self.part(name).snapshot())
        if not out:
            raise KeyError("this run has no particles")
        if not self.ranks.root:
            return None
        return {k: np.array(v) for k, v in out.items()}

    def agglomerates(self, options=None) -> dict:
        """The agglomerate measures now: :func:`turbagg.analysis.analyze_snapshot` of
        :meth:`particles` (what ``turbagg analyze`` gives for a snapshot at this time), with
        :class:`turbagg.analysis.AnalysisOptions` ``options`` (on MPI ranks on rank 0; None on
        the others)."""
        from turbagg.analysis import analyze_snapshot

        p = self.particles()
        if p is None:
            return None
        return analyze_snapshot(p["x"], p["radius"], p["contacts"], self.part("particles").box,
                                v=p.get("v"), u=p.get("u_fluid"), strain_rate=p.get("strain_rate"), t=self.t,
                                options=options)

    def add_callback(self, fn: Callable[["Simulation"], None], every: float) -> None:
        """Call ``fn(simulation)`` at t = 0 and every ``every`` units of simulated time after
        (rounded to whole fluid steps, like the output schedules), after that step's outputs.
        An exception in ``fn`` stops the run (the last checkpoint stays)."""
        if not (every > 0 and np.isfinite(every)):
            raise ConfigError(f"add_callback: every must be a positive time, got {every!r}")
        if not callable(fn):
            raise ConfigError(f"add_callback: {fn!r} is not callable")
        self._callbacks.append((StepSchedule(steps_for(every, self.dt)), fn))

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_case(cls, name_or_file: str | Path, *, set: dict[str, Any] | None = None, out: str | Path | None = None,
                  overwrite: bool = False, progress: bool | None = None) -> "Simulation":
        """A new run of a preset or TOML file with the dotted keys of ``set`` changed
        (``{"time.t_end": 2}``; what ``--set`` does on the command line), written to ``out``
        (default ``runs/<name>``)."""
        from turbagg.config import config_from

        cfg = config_from(name_or_file, set)
        return cls.create(cfg, Path("runs") / cfg.name if out is None else out, overwrite=overwrite,
                          progress=progress)

    @classmethod
    def create(cls, cfg: RunConfig, out_dir: str | Path, *, overwrite: bool = False, **kw) -> "Simulation":
        """A new run in ``out_dir`` (refuses a folder that already holds a run unless
        ``overwrite``). Nothing is written until :meth:`run`."""
        out = Path(out_dir)
        if (out / "run.h5").exists() and not overwrite:
            raise ConfigError(f"{out} already holds a run; use --resume to continue it or --overwrite")
        return cls(cfg, out, **kw)

    @classmethod
    def resume(cls, out_dir: str | Path, overrides: list[tuple[str, Any]] | None = None, **kw) -> "Simulation":
        """Continue the run in ``out_dir`` from its checkpoint, optionally with a later
        ``time.t_end`` or other output settings."""
        from turbagg.config import apply_overrides
        import tomllib

        out = Path(out_dir)
        cfg_path = out / "config.toml"
        if not cfg_path.is_file():
            raise ConfigError(f"cannot resume: {cfg_path} not found")
        overrides = overrides or []
        bad = [k for k, _ in overrides if not any(k == r or (r.endswith(".") and k.startswith(r))
                                                   for r in RESUMABLE_KEYS)]
        if bad:
            raise ConfigError(f"cannot change {', '.join(bad)} on resume (only time.t_end, output.* and run.backend)")
        data = tomllib.loads(cfg_path.read_text())
        from turbagg.config import validate_config

        cfg = validate_config(apply_overrides(data, overrides), str(cfg_path))
        arrays, attrs, path, verified = _load_on_root(out, Ranks.launched())
        step = int(attrs["step"])
        if float(attrs["dt"]) != cfg.fluid.dt:
            raise ConfigError(f"{path}: checkpoint dt differs from config fluid.dt")
        good = _GoodCheckpoint(path, step * cfg.fluid.dt, verified)
        return cls(cfg, out, checkpoint=arrays, step=step, append=True,
                   wall_before=float(attrs.get("wall_s", 0.0)), resumed_from=good, **kw)

    # -- main loop --------------------------------------------------------------------------
    def run(self, until: float | None = None, steps: int | None = None) -> dict[str, Any]:
        """Advance to ``time.t_end``, or to the simulated time ``until``, or by ``steps`` fluid
        steps (whichever is given; neither beyond ``time.t_end``), writing outputs on their
        schedules, outputs and a checkpoint at the end; returns the summary. A later call
        continues the same run in the same files."""
        self._target = self._target_step(until, steps)
        return self._run()

    def _target_step(self, until: float | None, steps: int | None) -> int:
        if until is not None and steps is not None:
            raise ConfigError("run: give until or steps, not both")
        if steps is not None:
            if isinstance(steps, bool) or int(steps) != steps or steps < 0:
                raise ConfigError(f"run: steps must be a whole number >= 0, got {steps!r}")
            target = self.step + int(steps)
        elif until is not None:
            target = int(round(until / self.dt))
        else:
            target = self.n_end
        if target > self.n_end:
            raise ConfigError(f"run: t = {target * self.dt:.6g} is beyond time.t_end = {self.cfg.time.t_end:g}; "
                              "set a later time.t_end")
        return max(target, self.step)

    def _run(self) -> dict[str, Any]:
        cfg = self.cfg
        text = to_toml(cfg)
        attrs = provenance_attrs(text)
        self._write(self.out, lambda: self.out.mkdir(parents=True, exist_ok=True))
        self._write(self.out / "config.toml", lambda: write_text_atomic(self.out / "config.toml", text), len(text))
        if not self.append:  # a folder being overwritten must not fall back to the old run's checkpoints
            self._write(self.out / "checkpoint.h5", lambda: remove_checkpoints(self.out / "checkpoint.h5"))
        writer = self._write(self.out / "run.h5", lambda: RunWriter(self.out / "run.h5", attrs, append=self.append))
        self._fields = None
        if any(p.writes_fields for p in self.parts):
            self._fields = self._write(self.out / "fields.h5",
                                       lambda: FieldWriter(self.out / "fields.h5", attrs, append=self.append))
        if self.append:
            self._prepare_append(writer)
        self.append = True  # from here on the files hold this run: a later call continues them
        return self._loop(writer, attrs)

    def _prepare_append(self, writer: RunWriter) -> None:
        """On resume: keep a newest checkpoint that failed its checks aside (so the next
        rotation cannot push the sound one out), and drop outputs later than the state."""
        newest = self.out / "checkpoint.h5"
        if self._last_good is not None and self._last_good.path != newest and newest.exists():
            self._write(bad_path(newest), lambda: os.replace(newest, bad_path(newest)))
        self._write(self.out / "run.h5", lambda: writer.truncate_after(self.t))
        if any(p.writes_fields for p in self.parts):
            self._write(self.out / "fields.h5", lambda: self._fields.truncate_after(self.t))

    def _loop(self, writer: RunWriter, attrs: dict[str, str]) -> dict[str, Any]:
        cfg, dt = self.cfg, self.dt
        every_ts = StepSchedule(steps_for(cfg.output.interval, dt))
        every_spec = StepSchedule(steps_for(cfg.output.spectrum_interval, dt))
        every_snap = StepSchedule(steps_for(cfg.output.snapshot_interval, dt))
        self._every_field = StepSchedule(steps_for(cfg.output.field_interval, dt))
        every_ckpt = StepSchedule(steps_for(cfg.output.checkpoint_interval, dt))
        wall_ckpt = WallSchedule(cfg.output.checkpoint_wall)
        clock = _Clock()

        # Ctrl-C is taken from before the first checkpoint on: once that file exists, an
        # interrupt ends the run at a step boundary with a checkpoint (never a traceback)
        previous = signal.signal(signal.SIGINT, self._request_stop) if _main_thread() else None
        bar, interrupted = None, False
        try:
            if self.step == 0:
                self._checkpoint(attrs, clock)
                self._output(writer, every_ts, every_spec, every_snap, force=True)
                self._call_back()
            bar = self._progress_bar()
            while self.step < self._target:
                self._advance()
                clock.steps += 1
                self._output(writer, every_ts, every_spec, every_snap)
                self._call_back()
                if every_ckpt.due(self.step) or wall_ckpt.due() or self.step == self._target:
                    self._checkpoint(attrs, clock)
                    wall_ckpt.reset()
                if bar is not None:
                    bar.update(1)
                    if every_ts.due(self.step):
                        bar.set_postfix_str(f"t={self.t:.3f}/{cfg.time.t_end:g}", refresh=False)
                if self.ranks.any(self._stop_requested):
                    interrupted = True
                    self._checkpoint(attrs, clock)
                    break
        finally:
            self._settle()
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if bar is not None:
                bar.close()
        def summarize():
            summary = self._summary(clock, interrupted)
            write_text_atomic(self.out / "summary.json", json.dumps(summary, indent=2) + "\n")
            return summary
        return self.ranks.agree(self._write(self.out / "summary.json", summarize))

    def _call_back(self) -> None:
        for schedule, fn in self._callbacks:
            if schedule.due(self.step):
                self._settle()
                fn(self)

    def _settle(self) -> None:
        """Every part's state where its readers find it (before outputs, checkpoints, callbacks
        and the API's reads; :meth:`turbagg.run.part.Part.settle`)."""
        for part in self.parts:
            part.settle()

    def _request_stop(self, signum, frame) -> None:
        if self._stop_requested:  # a second Ctrl-C: stop at once
            raise KeyboardInterrupt
        self._stop_requested = True
        if self.ranks.root:  # the launcher passes Ctrl-C to every rank: say it once
            print("\ninterrupt: finishing the current step and writing a checkpoint...", file=sys.stderr)

    def _progress_bar(self):
        if not self.progress or self.step >= self._target:
            return None
        from tqdm import tqdm

        return tqdm(total=self._target, initial=self.step, unit="step", dynamic_ncols=True, mininterval=1.0,
                    desc=f"t_end={self.cfg.time.t_end:g}", file=sys.stderr)

    # -- outputs ----------------------------------------------------------------------------
    def _advance(self) -> None:
        """One outer step Δt_f of the run (the driver advances every part it couples)."""
        self._driver.step(self.step + 1)
        self.step += 1
        self._at_step()

    def _at_step(self) -> None:
        for part in self.parts:
            part.set_time(self.step, self.t)

    def _where(self) -> str:
        """Which checkpoint a stopped run can continue from (one written or verified by this run)."""
        good = self._last_good
        if good is None:
            return "no checkpoint was written"
        note = "" if good.verified else " (written without checksums, not verified)"
        return f"the last good checkpoint is {good.path}{note}, t = {good.t:.6g}"

    # -- writes -----------------------------------------------------------------------------
    def _write(self, target: Path, write: Callable[[], Any], nbytes: int = 0):
        """``write()`` of ``target`` under :meth:`_writing`, on the root rank only (None on the
        others); a failure there raises the same :class:`OutputError` on every rank."""
        def written():
            with self._writing(target, nbytes):
                return write()

        return self.ranks.on_root(written, errors=(OutputError,))

    @contextmanager
    def _writing(self, target: Path, nbytes: int = 0):
        """Run a write of ``target``: first check that ``nbytes`` plus :data:`SPACE_MARGIN` are
        free, then turn any OSError of the write into an :class:`OutputError` naming the file
        and what is kept (the writers have already removed their partial output)."""
        try:
            free = shutil.disk_usage(_existing_folder(target)).free
            if free < nbytes + SPACE_MARGIN:
                raise OutputError(f"could not write {target}: only {free / 2**20:.1f} MiB free on its disk "
                                  f"(needs {(nbytes + SPACE_MARGIN) / 2**20:.1f} MiB); nothing was written; "
                                  f"{self._kept()}")
            yield
        except OSError as err:
            raise OutputError(f"could not write {target} ({_reason(err)}); the partial write was removed; "
                              f"{self._kept()}") from None

    def _kept(self) -> str:
        """What a run stopped by a failed write leaves to continue from."""
        good = self._last_good
        if good is None or not good.path.exists():
            return "no checkpoint to continue from: start the run again once there is space"
        return (f"kept: {good.path} (t = {good.t:.6g}) and every output written before; once the cause is removed "
                f"(space made, say), continue with 'turbagg run --resume {self.out}'")

    def _output(self, writer: RunWriter, every_ts: StepSchedule, every_spec: StepSchedule,
                every_snap: StepSchedule, force=False) -> None:
        last = self.step == self._target
        if force or last or any(e.due(self.step) for e in (every_ts, every_spec, every_snap, self._every_field)):
            self._settle()
        if force or last or every_ts.due(self.step):
            row: dict[str, Any] = {"t": self.t}
            for part in self.parts:
                sample = part.sample()
                msg = part.check_sample(sample, self.step, self.t)
                if msg:
                    raise RunError(f"{msg}; {self._where()}")
                row.update({k: sample[k] for k in part.series})
            self._write(self.out / "run.h5", lambda: writer.append_timeseries(row),
                        8 * sum(np.size(v) for v in row.values()))
        sidecar = False
        if force or last or every_spec.due(self.step):
            for part in self.parts:
                spectrum = part.spectrum()
                if spectrum is not None:
                    self._write(self.out / "run.h5", lambda: writer.append_spectrum(self.t, *spectrum),
                                8 * np.size(spectrum[1]))
        if force or last or every_snap.due(self.step):
            snap: dict[str, np.ndarray] = {}
            for part in self.parts:
                snap.update(part.snapshot())
            if snap:
                self._write(self.out / "run.h5", lambda: writer.write_snapshot(self.t, snap),
                            sum(np.asarray(v).nbytes for v in snap.values()))
                sidecar = True
        fields = any(p.writes_fields for p in self.parts)
        if fields and (force or last or self._every_field.due(self.step)):
            for part in self.parts:
                if part.writes_fields:
                    u = part.velocity_field()
                    self._write(self.out / "fields.h5", lambda: self._fields.write(self.t, u), np.size(u) * 4)
            sidecar = True
        if sidecar:
            self._write(self.out / "run.xdmf", lambda: write_xdmf(self.out))

    def _checkpoint(self, attrs: dict[str, str], clock: _Clock) -> None:
        self._settle()
        arrays: dict[str, np.ndarray] = {}
        for part in self.parts:
            msg = part.check_state(self.step, self.t)
            if msg:
                raise RunError(f"{msg}; checkpoint not overwritten: {self._where()}")
            arrays.update(part.checkpoint())
        ck_attrs = dict(attrs)
        ck_attrs.update(step=self.step, t=self.t, dt=self.dt, wall_s=self.wall_before + clock.elapsed())
        target = self.out / "checkpoint.h5"
        self._write(target, lambda: write_checkpoint(target, arrays, ck_attrs),
                    sum(np.asarray(a).nbytes for a in arrays.values()))
        self._last_good = _GoodCheckpoint(target, self.t)

    def _summary(self, clock: _Clock, interrupted: bool) -> dict[str, Any]:
        ts = read_timeseries(self.out / "run.h5")
        t = ts["t"]
        window = t >= self.cfg.output.average_from - 1e-12
        final = {k: _finite_or_none(v[-1:]) for k, v in ts.items() if v.ndim == 1 and k != "t"}
        means = {k: _finite_or_none(v[window]) for k, v in ts.items() if v.ndim == 1 and k != "t" and window.any()}
        wall = clock.elapsed()
        return {
            "t": float(t[-1]),
            "steps": self.step,
            "finished": self.step >= self.n_end,
            "interrupted": interrupted,
            "final": final,
            "mean": means,
            "average_from": self.cfg.output.average_from,
            "average_samples": int(window.sum()),
            "wall_s": wall,
            "wall_total_s": self.wall_before + wall,
            "s_per_step": wall / clock.steps if clock.steps else None,
        }


def _load_on_root(out: Path, ranks: Ranks):
    """(arrays, attrs, path, verified) of :func:`_load_for_resume`, read and checked on rank 0
    only: the other ranks get the attributes, None for the fields and the particles (the root
    sends each rank its block of the grid and its particles), and every other array; a
    checkpoint that fails there fails on every rank."""
    loaded = ranks.on_root(lambda: _load_for_resume(out))
    if ranks.size == 1:
        return loaded.arrays, loaded.attrs, loaded.path, loaded.verified
    attrs, names, path, verified = ranks.agree(
        (loaded.attrs, list(loaded.arrays), loaded.path, loaded.verified) if ranks.root else None)
    rest = ranks.agree({k: v for k, v in loaded.arrays.items() if not k.startswith(ROOT_HELD)} if ranks.root else None)
    return (loaded.arrays if ranks.root else dict.fromkeys(names) | rest), attrs, path, verified


def _load_for_resume(out: Path):
    """The newest sound checkpoint of ``out``, saying on stderr which one failed and why."""
    newest = out / "checkpoint.h5"
    try:
        loaded = load_sound_checkpoint(newest)
    except CheckpointError as err:
        raise ConfigError(f"cannot resume {out}: {err}") from None
    if "kept" in loaded.attrs:
        raise ConfigError(f"cannot resume {out}: {loaded.path} is the kept final field of a finished run "
                          "(turbagg.run.keep), which can start new runs (fluid.init) but holds no state to continue")
    t = int(loaded.attrs["step"]) * float(loaded.attrs["dt"])
    for problem in loaded.problems:
        aside = f"; it is kept as {bad_path(newest).name}" if newest.exists() else ""
        print(f"resume: {problem}{aside}; continuing from {loaded.path} (t = {t:.6g})", file=sys.stderr)
    if not loaded.verified:
        print(f"resume: {loaded.path} has no checksums (written by an older turbagg); continuing from it "
              "unchecked", file=sys.stderr)
    return loaded


def _existing_folder(path: Path) -> Path:
    """The nearest existing folder at or above ``path`` (whose disk a write would use)."""
    path = Path(path).absolute()
    while not path.is_dir() and path != path.parent:
        path = path.parent
    return path


def _reason(err: OSError) -> str:
    """A short reason for a failed write: the system's words for its errno, else its message."""
    if err.errno:
        return os.strerror(err.errno)
    return " ".join(str(err).split())


def _finite_or_none(values: np.ndarray) -> float | None:
    """Mean of the finite entries, or None when there are none (summary.json stays strict JSON:
    quantities such as v_par are undefined, NaN in run.h5, while no agglomerate exists)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else None


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def load_run_config(out_dir: str | Path) -> RunConfig:
    """The resolved config of an existing run directory."""
    return config_from_toml_text((Path(out_dir) / "config.toml").read_text(), str(out_dir))
