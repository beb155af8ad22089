"""The fluid part of a run: the pseudo-spectral solver of :mod:`turbagg.fluid.solver` and its
state (paper §2.2; physics.md §1), its initial field, timeseries, spectra, velocity fields and
checkpoint arrays.

In a fluid-only run it drives the loop; in a coupled run the coupling part advances it and
spins it up first (:meth:`FluidPart.spin_up`).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from turbagg.config import SPINUP_FROM_RANDOM, ConfigError, RunConfig
from turbagg.io.checkpoint import CheckpointError, is_checksummed, read_checkpoint
from turbagg.run.part import Part

__all__ = ["FluidPart", "FLUID_SERIES"]

#: The timeseries quantities of the fluid, in file order after ``t``.
FLUID_SERIES = ("q", "epsilon", "u0", "l0", "lambda", "eta", "re_lambda", "re_lambda_q", "t_l", "tau_eta",
                "u_eta", "power_in", "cfl")


#: The datasets of a checkpoint holding its FFT plans (pyFFTW wisdom: double, single, long double).
WISDOM_KEYS = tuple(f"fft/wisdom{i}" for i in range(3))


def _wisdom(arrays: dict[str, np.ndarray] | None, backend: str):
    """The FFT plans a checkpoint carries (pyFFTW wisdom), or None; only the CPU's FFTs plan
    (a CPU checkpoint resumed on the GPU leaves them)."""
    if arrays is None or WISDOM_KEYS[0] not in arrays or backend != "cpu":
        return None
    return tuple(bytes(arrays[k].tobytes()) for k in WISDOM_KEYS)


def _init_wisdom(cfg: RunConfig) -> dict[str, np.ndarray] | None:
    """The FFT wisdom of the checkpoint a new run starts from (``fluid.init``), when it has any
    and the run plans with pyFFTW: planned from it, the run's transforms are the spin-up's,
    whatever the planner's timings in this process, so runs started from one spin-up (in one
    process or another, on this machine or one like it) take the same round-off."""
    import h5py

    from turbagg.fluid.fft import resolve_backend

    init = cfg.fluid.init
    if not init.endswith((".h5", ".hdf5")) or not Path(init).is_file() or resolve_backend(cfg.fluid.fft) != "pyfftw":
        return None
    try:
        with h5py.File(init, "r") as f:
            if not all(k in f for k in WISDOM_KEYS):
                return None
            return {k: f[k][()] for k in WISDOM_KEYS}
    except OSError:  # an unreadable file: reported with its reason when the field is read
        return None


class FluidPart(Part):
    """The fluid solver and its state inside a run."""

    name = "fluid"
    series = FLUID_SERIES
    writes_fields = True

    def __init__(self, cfg: RunConfig, checkpoint: dict[str, np.ndarray] | None, backend):
        from turbagg.fluid.solver import FluidSolver

        fc = cfg.fluid
        self.cfg = cfg
        self.solver = FluidSolver(
            fc.n, fc.nu, fc.dt, dealias=fc.dealias, dtype=fc.dtype, forcing_power=cfg.forcing.power,
            k_f=cfg.forcing.k_f, fft=fc.fft, threads=fc.threads or backend.default_threads(),
            wisdom=_wisdom(checkpoint if checkpoint is not None else _init_wisdom(cfg), backend.name),
            backend=backend,
        )
        self.state = None

    @property
    def box(self) -> float:
        """Side L of the periodic box (the grid's)."""
        return self.solver.grid.length

    # -- initial state ----------------------------------------------------------------------
    def start(self, progress: bool | None) -> None:
        # on MPI ranks rank 0 builds the initial field and sends each rank its block
        self.state = self.solver.make_state(self._initial_field() if self.solver.layout.rank == 0 else None)

    def restore(self, arrays: dict[str, np.ndarray], step: int) -> None:
        self.state = self.solver.restore_state(arrays["fluid/u_hat"], arrays.get("fluid/rhs_prev"),
                                               step * self.cfg.fluid.dt, step)

    def spinup_time(self) -> float:
        """Particle-free spin-up before the particles are inserted (``fluid.spinup``; at least
        :data:`turbagg.config.SPINUP_FROM_RANDOM` when the checkpoint named by ``fluid.init``
        is missing)."""
        fc = self.cfg.fluid
        if self._missing_checkpoint():
            return max(fc.spinup, SPINUP_FROM_RANDOM)
        return fc.spinup

    def _missing_checkpoint(self) -> bool:
        init = self.cfg.fluid.init
        return init.endswith((".h5", ".hdf5")) and not Path(init).is_file() and self.cfg.kind == "coupled"

    def spin_up(self, duration: float, progress: bool | None) -> None:
        """Advance the state without particles for ``duration``, then reset it to t = 0."""
        steps = int(round(duration / self.cfg.fluid.dt))
        if steps <= 0:
            return
        root = self.solver.layout.rank == 0  # on MPI ranks, rank 0 reports
        if root:
            print(f"spinning up the fluid without particles for t = {duration:g} ({steps} steps) before "
                  "inserting the particles", file=sys.stderr)
        bar = None
        if root and progress is not False and self.cfg.output.progress:
            from tqdm import tqdm

            bar = tqdm(total=steps, unit="step", desc="spin-up", mininterval=1.0, file=sys.stderr)
        for _ in range(steps):
            self.solver.step(self.state)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        self.solver.check_finite(self.state)
        self.state.t, self.state.step = 0.0, 0

    def _initial_field(self) -> np.ndarray:
        from turbagg.fluid import initial

        fc = self.cfg.fluid
        grid = self.solver.grid
        if self._missing_checkpoint():
            print(f"fluid.init: {fc.init} not found; starting from a random field (seed {fc.seed}, energy "
                  f"{fc.init_energy:g}) and spinning it up first", file=sys.stderr)
            return initial.random_field(grid, seed=fc.seed, energy=fc.init_energy, k_peak=fc.init_k_peak)
        if fc.init == "random":
            return initial.random_field(grid, seed=fc.seed, energy=fc.init_energy, k_peak=fc.init_k_peak)
        if fc.init == "taylor-green":
            return initial.taylor_green(grid, amplitude=fc.amplitude)
        if fc.init == "taylor-green-2d":
            return initial.taylor_green_2d(grid, amplitude=fc.amplitude)
        if fc.init == "abc":
            return initial.abc(grid, A=fc.amplitude, B=fc.amplitude, C=fc.amplitude)
        path = Path(fc.init)
        if not path.is_file():
            raise ConfigError(f"fluid.init: {fc.init!r} is neither a known initial field nor an existing file")
        _check_initial_file(path)
        return initial.from_hdf5(path, grid)

    # -- stepping and outputs ---------------------------------------------------------------
    def step(self, step: int) -> None:
        self.solver.step(self.state)

    def set_time(self, step: int, t: float) -> None:
        self.state.t = t

    def sample(self) -> dict[str, Any]:
        d = self.solver.diagnostics(self.state)
        d["cfl"] = self.solver.cfl(self.state)
        return d

    def check_sample(self, sample: dict[str, Any], step: int, t: float) -> str | None:
        for name in ("q", "epsilon"):
            if not np.isfinite(sample[name]):
                return f"non-finite {name} at step {step}, t = {t:.6g}"
        if not np.isfinite(sample["cfl"]) or sample["cfl"] > self.cfg.fluid.cfl_max:
            return (f"CFL = {sample['cfl']:.4g} exceeds fluid.cfl_max = {self.cfg.fluid.cfl_max:g} at step {step}, "
                    f"t = {t:.6g}; reduce fluid.dt")
        return None

    def check_state(self, step: int, t: float) -> str | None:
        from turbagg.fluid.solver import FluidInstabilityError

        try:
            self.solver.check_finite(self.state)
        except FluidInstabilityError as err:
            return str(err)
        return None

    def spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        return self.solver.spectrum(self.state)

    def velocity_field(self) -> np.ndarray:
        # on MPI ranks on rank 0, which writes fields.h5 (None on the others)
        return self.solver.velocity(self.state, root=True)

    def checkpoint(self) -> dict[str, np.ndarray]:
        # the whole grid on the rank that writes the checkpoint (rank 0), None on the others
        out = {f"fluid/{k}": v for k, v in self.solver.host_arrays(self.state, root=True).items()}
        for i, w in enumerate(self.solver.export_wisdom() or ()):
            out[f"fft/wisdom{i}"] = np.frombuffer(w, dtype=np.uint8)
        return out


def _check_initial_file(path: Path) -> None:
    """Refuse a ``fluid.init`` file HDF5 cannot open, or a checkpoint failing its checksums."""
    try:
        if is_checksummed(path):
            read_checkpoint(path)
    except CheckpointError as err:
        raise ConfigError(f"fluid.init: {err}") from None
