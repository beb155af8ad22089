"""The part protocol: what every piece of a run (fluid, particles, their coupling) offers the
run loop of :class:`turbagg.run.simulation.Simulation`.

A run is a composition of parts (:func:`turbagg.run.compose.compose`). The loop never asks
which parts exist: it starts or restores each in order, lets the composition's *driver* advance
one outer step Δt_f, and collects from every part its timeseries entries, snapshot fields,
spectrum, velocity field and checkpoint arrays. A part that has none of one kind returns the
empty default of :class:`Part`.

Lifecycle: ``__init__`` builds the machinery and checks the config (cheap, and before anything
long runs); then exactly one of :meth:`Part.start` (a new run) or :meth:`Part.restore` (from a
checkpoint); then :meth:`Part.step` (the driver only) and the outputs, each preceded by
:meth:`Part.settle`.
"""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["Part"]


class Part:
    """Base of the parts of a run; every method has an empty default."""

    #: The part's name in a composition (``Simulation.part(name)``).
    name = "part"
    #: Timeseries names this part writes (in file order after ``t``).
    series: tuple[str, ...] = ()
    #: Whether the part writes the velocity field (``fields.h5``).
    writes_fields = False

    def start(self, progress: bool | None) -> None:
        """Build the initial state of a new run."""

    def restore(self, arrays: dict[str, np.ndarray], step: int) -> None:
        """Take the state of ``step`` from checkpoint ``arrays`` (those of :meth:`checkpoint`)."""

    def step(self, step: int) -> None:
        """Advance one outer step Δt_f, to ``step`` (driver only)."""
        raise NotImplementedError(f"{type(self).__name__} does not drive a run")

    def set_time(self, step: int, t: float) -> None:
        """The run is at ``step``, time ``t = step · Δt_f`` (never accumulated)."""

    def sample(self) -> dict[str, Any]:
        """Observables of the present state: at least the :attr:`series` entries."""
        return {}

    def check_sample(self, sample: dict[str, Any], step: int, t: float) -> str | None:
        """A message when ``sample`` shows a failed run (non-finite, CFL too large), else None."""
        return self.check_state(step, t)

    def check_state(self, step: int, t: float) -> str | None:
        """A message when the state cannot be checkpointed (non-finite values), else None."""
        return None

    def snapshot(self) -> dict[str, np.ndarray]:
        """Per-particle fields of a snapshot (``run.h5``, ``snapshots/``)."""
        return {}

    def spectrum(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Shell spectrum (k, E(k)) for ``run.h5``, or None."""
        return None

    def velocity_field(self) -> np.ndarray | None:
        """The physical velocity field for ``fields.h5`` (only when :attr:`writes_fields`)."""
        return None

    def settle(self) -> None:
        """Bring state that the part keeps elsewhere between its steps (on a device) back to
        where its outputs, checkpoints and readers find it; the run calls it before any of
        those."""

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything :meth:`restore` needs to continue bit for bit. On MPI ranks the arrays
        are needed on rank 0, which writes the checkpoint (the others may hold None), and
        :meth:`restore` gets them there (None on the other ranks)."""
        return {}
