"""The backend seam: one table of targets, each giving the physics modules what they run on.

A physics module (the fluid solver, the coupled stepper) never imports numba's parallel
machinery, an FFT library or an array library for its hot loops itself: it takes them from a
:class:`Backend`. An entry of :data:`BACKENDS` names the module that builds it; the CPU entry
(:mod:`turbagg.backends.cpu`) lowers the point functions to numba ``njit``/``prange`` loops on
NumPy arrays with pyFFTW, scipy or NumPy FFTs. The contract an entry fulfils is written in
``docs/architecture.md``.

A name that is not in the table, or whose libraries are missing, raises
:class:`BackendError`; nothing falls back to another backend.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

__all__ = ["Backend", "BackendError", "BACKENDS", "CouplingKernels", "ParticleKernels", "get_backend"]


class BackendError(RuntimeError):
    """A backend that does not exist or cannot run here."""


@dataclass(frozen=True)
class CouplingKernels:
    """What the coupled stepper (:mod:`turbagg.coupling.stepper`) runs; each entry has the
    signature and the arithmetic of the CPU function it is named after (``turbagg.coupling``):

    interpolate, flow_at_particles (:mod:`~turbagg.coupling.interpolation`);
    fluid_forces (:mod:`~turbagg.coupling.forces`); local_volume_fraction
    (:mod:`~turbagg.coupling.volume_fraction`); substep_mask, store_pair
    (:mod:`~turbagg.coupling.mts`); spread_add (:mod:`~turbagg.coupling.spreading`), fill_zero
    (:mod:`~turbagg.coupling.kernels`).
    """

    interpolate: Callable
    flow_at_particles: Callable
    fluid_forces: Callable
    local_volume_fraction: Callable
    substep_mask: Callable
    store_pair: Callable
    spread_add: Callable
    fill_zero: Callable


@dataclass(frozen=True)
class ParticleKernels:
    """What the DEM offers the runs and the coupling (``turbagg.particles``): advance,
    mass_terms (:mod:`~turbagg.particles.integrator`), advance_split
    (:mod:`~turbagg.particles.handover`); evaluated, on a contact set
    (:mod:`~turbagg.particles.contacts`); and hold(state, contacts, masses), the particles as
    the coupled stepper holds them between two settles, in the backend's arrays
    (:class:`turbagg.particles.held.HeldSet`)."""

    advance: Callable
    mass_terms: Callable
    advance_split: Callable
    evaluated: Callable
    hold: Callable


class Backend:
    """What a target gives the physics modules; each part is loaded on first use, so a fluid-only
    run imports no particle kernel (and the fluid and particle layers stay independent).

    name : the table key.
    xp : the array namespace the fields and particle arrays live in.
    fluid : the kernels of the spectral step (``build_inverse_inputs``, ``cross_product``,
        ``spectral_update``, ``low_mode_energy``, ``max_abs_sum``; :mod:`turbagg.fluid.kernels`
        states their arithmetic).
    make_fft : ``make_fft(library, n, dtype, threads, wisdom)`` → an FFT object with the
        interface of :mod:`turbagg.fluid.fft` (planned forward/backward transforms, pruned
        ones, aligned buffers, ``scale``, exported plans).
    coupling : :class:`CouplingKernels`.    particles : :class:`ParticleKernels`.
    set_threads : ``set_threads(n)`` sets the threads of the backend's kernels for the process
        (n = 0: all cores) and returns the count set; a run calls it once
        (:func:`turbagg.run.compose.compose`).
    to_host, to_device : ``to_host(a)`` → a NumPy array of the backend array ``a`` (the same
        object on the CPU), ``to_device(a)`` → the backend array of a NumPy array (the same
        object on the CPU); outputs and checkpoints cross the seam through them only.
    synchronize : ``synchronize()`` waits for the work queued on the device (benchmarks call it
        before reading a clock).    device : ``device()`` → the processor's or card's name.
    default_threads : ``default_threads()`` → the FFT threads of a run with ``fluid.threads = 0``
        (all cores on the CPU, the cores shared out among the ranks of a distributed run).
    comm : the MPI communicator of a distributed entry, whose ranks share the fields; None for
        an entry that runs in one process.
    parts : the parts this entry provides, of ("fluid", "particles", "coupling"); a run that
        needs another one is refused before it starts (:meth:`require`).

    The entry (:data:`BACKENDS`) is a module, or the object its ``load()`` returns, that
    defines one function per part (``xp()``, ``fluid()``, ``make_fft()``, ``coupling()``,
    ``particles()``), ``set_threads(n)``, ``default_threads()``, ``to_host(a)``, ``to_device(a)``,
    ``synchronize()``, ``device()``, ``comm`` and ``PARTS``.
    """

    def __init__(self, name: str, entry):
        self.name = name
        self._entry = entry
        self.set_threads: Callable[[int], int] = entry.set_threads
        self.to_host: Callable = entry.to_host
        self.to_device: Callable = entry.to_device
        self.synchronize: Callable[[], None] = entry.synchronize
        self.device: Callable[[], str] = entry.device
        self.default_threads: Callable[[], int] = entry.default_threads
        self.comm = entry.comm
        self.parts: tuple[str, ...] = tuple(entry.PARTS)

    def require(self, parts) -> None:
        """BackendError unless this entry provides every one of ``parts``."""
        missing = [p for p in parts if p not in self.parts]
        if missing:
            raise BackendError(f"backend {self.name!r} has no {' or '.join(missing)} kernels yet (it runs "
                               f"{', '.join(self.parts)}); run this case with run.backend = \"cpu\"")

    @cached_property
    def xp(self):
        return self._entry.xp()

    @cached_property
    def fluid(self):
        return self._entry.fluid()

    @cached_property
    def make_fft(self) -> Callable:
        return self._entry.make_fft()

    @cached_property
    def coupling(self) -> CouplingKernels:
        return self._entry.coupling()

    @cached_property
    def particles(self) -> ParticleKernels:
        return self._entry.particles()

    def __repr__(self) -> str:
        return f"Backend({self.name!r})"


#: Backend name → the module of that entry (see :class:`Backend`).
BACKENDS = {"cpu": "turbagg.backends.cpu", "cuda": "turbagg.backends.cuda", "mpi": "turbagg.backends.mpi"}


_LOADED: dict[str, Backend] = {}


def get_backend(name: str = "cpu") -> Backend:
    """The backend ``name``, one object per name and process (BackendError if unknown or not
    importable here)."""
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
    if name not in _LOADED:
        try:
            entry = importlib.import_module(BACKENDS[name])
            if hasattr(entry, "load"):
                entry = entry.load()
        except ImportError as err:
            raise BackendError(f"backend {name!r} cannot run here: {err}") from err
        _LOADED[name] = Backend(name, entry)
    return _LOADED[name]
