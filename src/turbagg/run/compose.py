"""A run as a composition of parts (:mod:`turbagg.run.part`): which parts a config needs, in
which order, and which of them drives the loop.

=========  ===============================  ==========
run kind   parts, in order                  driver
=========  ===============================  ==========
fluid      fluid                            fluid
dem        particles                        particles
coupled    fluid, particles, coupling       coupling
=========  ===============================  ==========

The order is that of start, restore, timeseries columns and checkpoint entries; a part may
use the parts before it. The backend (:mod:`turbagg.backends`) is chosen and its threads set
here, once per run (``run.backend``; ``fluid.threads``, 0 = all cores, for the FFTs and every
kernel). A run started by ``mpiexec -n R`` with R > 1 runs on the distributed entry ``mpi``
(:func:`backend_name`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from turbagg.backends import Backend, BackendError, get_backend
from turbagg.config import RunConfig
from turbagg.run.part import Part

__all__ = ["Composition", "compose", "backend_name"]


@dataclass(frozen=True)
class Composition:
    """The parts of one run, the one that advances it, and the backend they run on."""

    parts: tuple[Part, ...]
    driver: Part
    backend: Backend | None = None


def _fluid(cfg, checkpoint, backend):
    from turbagg.run.fluid import FluidPart

    fluid = FluidPart(cfg, checkpoint, backend)
    return Composition((fluid,), fluid)


def _dem(cfg, checkpoint, backend):
    from turbagg.run.particles import DEMPart

    dem = DEMPart(cfg, backend=backend)
    return Composition((dem,), dem)


def _coupled(cfg, checkpoint, backend):
    from turbagg.run.coupled import CoupledPart
    from turbagg.run.fluid import FluidPart
    from turbagg.run.particles import DEMPart

    fluid = FluidPart(cfg, checkpoint, backend)
    dem = DEMPart(cfg, box=fluid.box, backend=backend)
    coupled = CoupledPart(cfg, fluid, dem)
    return Composition((fluid, dem, coupled), coupled)


#: Run kind (:attr:`turbagg.config.RunConfig.kind`) → its composition.
COMPOSITIONS = {"fluid": _fluid, "dem": _dem, "coupled": _coupled}
#: Run kind → the backend parts it needs (:meth:`turbagg.backends.Backend.require`).
NEEDS = {"fluid": ("fluid",), "dem": ("particles",), "coupled": ("fluid", "particles", "coupling")}


def compose(cfg: RunConfig, checkpoint: dict[str, np.ndarray] | None = None,
            backend: Backend | None = None) -> Composition:
    """The parts of the run ``cfg`` describes, built but neither started nor restored
    (``checkpoint`` only lends the fluid its FFT plans), on ``backend`` (default: the one
    ``run.backend`` names; BackendError if it is missing here or lacks a part the run needs)."""
    backend = backend or get_backend(backend_name(cfg.run.backend))
    backend.require(NEEDS[cfg.kind])
    backend.set_threads(cfg.fluid.threads)
    return replace(COMPOSITIONS[cfg.kind](cfg, checkpoint, backend), backend=backend)


def backend_name(name: str) -> str:
    """The backend entry a run (or a benchmark) asking for ``name`` (``run.backend``) takes:
    ``name``, except that one launched on R > 1 MPI ranks
    (:func:`turbagg.backends.mpi.world_size`) takes the distributed entry ``mpi`` for
    ``"cpu"`` (BackendError for ``"cuda"``: one GPU, one process)."""
    from turbagg.backends.mpi import world_size

    ranks = world_size()
    if ranks == 1 or name == "mpi":
        return name
    if name == "cpu":
        return "mpi"
    raise BackendError(f'run.backend = "{name}" runs in one process, but this run was started on {ranks} MPI '
                       'ranks; start it without mpiexec, or with run.backend = "cpu"')
