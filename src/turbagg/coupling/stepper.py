"""The coupled multiple-time-step loop: one fluid step with particle and collision sub-steps
(Dizaji & Marshall section 2.1 and section 3, after Marshall 2009; physics.md section 3).

Three time levels, ``dt_f > dt_p = dt_f / n_p > dt_c = dt_p / n_c`` (paper: 0.005, 10, 40).
One call of :meth:`CoupledStepper.step` advances fluid and particles by ``dt_f``:

1. *Fields.*  ``u`` and ``omega = curl u`` on the grid from the retained modes of u_hat^n:
   the six inverse FFTs the solver's step needs for ``u x omega`` anyway
   (``FluidSolver.physical_fields``; its step 5 below reuses them, ``fields_ready``), copied
   node-major for the gather.  The fluid is frozen at t^n over the whole fluid step
   (physics.md section 3).
2. *Particle steps*, ``n_p`` times ``dt_p``.  Each interpolates u and omega to the particle
   centres, computes the local volume fraction phi (when ``drag_crowding``) and the fluid force
   and torque once (Di Felice drag, viscous torque, Saffman and Magnus lift when ``lift``;
   :mod:`.forces`) and holds them fixed over the step.  With ``phi_update = "fluid_step"``
   phi is computed once, at the start of the fluid step, and held over its ``n_p`` particle
   steps ([choice], off by default).  Why that is allowed: phi counts whole particles within
   ``R_phi = 4 r_p``, so it changes in steps of ``(r_p / R_phi)^3 = 1/64`` when a centre crosses
   the ball's surface, and within one fluid step a centre moves ``|v_i - v_j| dt_f`` (about
   1e-3 at case 2's 0.2 and 0.005), under 2 % of ``R_phi``: holding phi delays such a step by
   at most ``dt_f``, as the frozen field delays the fluid's change.  In agglomerated states
   phi is the largest per-particle-step cost outside the DEM (a clustered ball holds dozens of
   neighbours; docs/performance.md).  The particles in contact, or whose gap could close
   within the step, together with their whole contact cluster, take ``n_c`` collision
   sub-steps of ``dt_c``; all others take one velocity-Verlet step of ``dt_p`` under the fluid
   force alone.  The criterion, its margin
   ``c_s (|v_i - v_j| + |a_i - a_j| dt_p / 2) dt_p + delta_sep`` and why the set is closed
   under contacts are in :mod:`.mts`.  The hand-over between the two sets is exact
   (``turbagg.particles.handover.advance_split``, physics.md section 3 [fix]): the free
   particles are in free flight during the sub-steps and the pair law does not see them, and
   when a contact force inside the sub-steps drives a sub-stepped particle into range of a free
   one's free-flight position, that particle joins the sub-steps there, in its free-flight
   state.  So each particle step equals the step with every particle sub-stepped (``"all"``)
   up to round-off, and the contact forces, acting on both partners of every pair, leave the
   total momentum to the fluid impulse.  A contact between two free particles that the criterion
   missed (only possible with ``margin_safety < 1``) is counted in ``late_contacts`` and taken
   at the next particle step.  From the second particle step of a fluid step on, the DEM reuses
   the contact forces its previous call ended with (``advance(reuse_forces=True)``: the
   sub-stepped particles have not moved since, and the free ones have no contact), so the
   particle steps join as its sub-steps do; the first particle step re-evaluates them, so that
   a run restarted from a checkpoint (always at a fluid step's start) takes the same steps.
3. *Impulse.*  Each particle's fluid impulse ``J = sum_k dt_p F_F^k`` over the step: exactly
   what the integrator applied (the fluid force enters it as the fixed external force).
4. *Reaction* (two-way only).  ``-J / dt_f`` (the fluid force averaged over the particle
   steps) spread with the chosen kernel (:mod:`.spreading`) at the particle positions at the
   start of particle step ``n_p // 2`` (the middle of the fluid step for even ``n_p``, a
   [choice]; the impulse identity holds for any positions), transformed with planned forward
   FFTs (``/N^3``, ``/rho_f``) to ``f_p_hat``, so that
   ``rho_f dt_f f_p_hat[:, 0, 0, 0] (2 pi)^3 = -sum_p J_p`` to round-off: the fluid's mean
   momentum changes by exactly minus what the particles received (``FluidSolver.step``
   applies ``f_p_hat`` with its own Euler weight, not AB2-extrapolated).
5. *Fluid.*  ``solver.step(state, f_p_hat, fields_ready=True)``; one-way passes ``None``,
   so the fluid is bit-for-bit the particle-free run (the reused fields are the numbers its
   step would compute).

Statistics returned by :meth:`~CoupledStepper.step` (means over the ``n_p`` particle steps,
forces and velocities at the start of each particle step; box volume ``V = (2 pi)^3``)
    substepped_fraction  fraction of the particles that took collision sub-steps.
    drag_dissipation     ``sum_p F_F . (u - v) / V``: the power the particles take from the
                         fluid through slip, per unit volume (rho_f = 1: per unit mass), the
                         rate comparable with epsilon.  It is *not* part of epsilon = 2 nu
                         sum k^2 e(k), which the paper reports from the fluid gradients only
                         (section 3.1).  The lift forces are normal to the slip and add
                         nothing: it is the drag's ``sum 3 pi mu d f |u - v|^2 / V >= 0``.
    power_to_particles   ``sum_p F_F . v / V``: the rate of work of the fluid force on the
                         particles' motion; ``drag_dissipation + power_to_particles =
                         sum_p F_F . u / V`` is the rate at which the fluid loses energy to
                         the reaction (two-way, up to the spreading/interpolation error; in
                         one-way the fluid does not feel it).
    impulse              (3,) ``sum_p J_p`` over the step, the momentum the fluid gave the
                         particles (the fluid got minus this in two-way).
    list_rebuilds        neighbour-list rebuilds forced by the look-ahead check (.mts).
    late_contacts        unbonded listed pairs found overlapping at a selection: contacts the
                         closing criterion missed, which opened during a particle's free step
                         and are taken (sub-stepped) from this particle step on.  0 when the
                         criterion holds; a count > 0 says to raise ``margin_safety``.
                         (The overlapping pairs of a fresh DEM system, whose contacts were
                         never evaluated, are not counted.)
    handover_added       free particles that joined the sub-steps inside a particle step
                         because a sub-stepped particle reached them
                         (``turbagg.particles.handover``).
    frozen_contacts      with ``handover="count"`` (the scheme before the exact hand-over):
                         pair evaluations (pairs times sub-steps) in which the law acted
                         against a held partner; 0 with ``"join"``.
    missed_contacts      with ``"count"``: contacts at a held particle's free-flight position
                         that the step did not take; 0 with ``"join"``.
    timing               wall seconds: ``fluid`` (solver.step), ``interpolation`` (the 6
                         inverse FFTs and the gathers), ``fluid_forces`` (phi, forces,
                         impulse, statistics), ``collisions`` (selection, DEM advance with the
                         watch of the pairs between sub-stepped and free particles, free
                         flight), ``spreading`` (spreading and the 3 forward FFTs); their sum
                         is the step.  On a GPU each clock read waits for the device first.

State: the stepper keeps no state from one step to the next but the particles it holds
(fields, forces and the selection are rebuilt every step from the fluid state and the DEM
system, and :meth:`~CoupledStepper.settle` writes the held particles back), so a checkpoint of the fluid
state (u_hat, rhs_prev, t, step), the particle state and the DEM contact history continues
bit-for-bit in a fresh stepper (tests/unit/test_coupling_stepper.py); there is no
get_state/set_state. The look-ahead check may rebuild the DEM neighbour list or widen its skin
(``turbagg.particles.contacts.cover_flight``): neither changes any result (a listed pair out of
reach contributes exact zeros to the contact sums), so a restarted run with the original skin
stays bit-for-bit.

Where the arrays live: the grid fields and the per-particle arithmetic of a particle step
(u and omega at the centres, phi, the fluid force and torque, the slip, the impulse, the
spreading positions, the accelerations and the selection's mask) are arrays of the fluid's
backend (``solver.xp``: NumPy on the CPU, the device's on a GPU), and the coupling kernels take
and return them.  The particles are held in the same arrays from step to step
(``backend.particles.hold``, :class:`turbagg.particles.held.HeldSet`): the stepper reads x, v
and Omega from the held set, which also looks ahead, lists the pairs and advances the split
set.  :meth:`~CoupledStepper.settle` writes the state and the contact set back into the DEM
system; the run calls it before its outputs, checkpoints, callbacks and the API's reads
(:meth:`turbagg.run.part.Part.settle`), and the stepper before it reads the particles itself.
On the CPU the held set is the DEM's own arrays, so nothing is copied; on a GPU the particles
go up once after each settle and come back at the next one, so between two outputs no
per-particle or per-pair array crosses.

Why 6 fields and not the 12 ``[u; grad u]``: the fluid forces need u and omega only, so the
step does half the transforms, gathers half the data and holds half the grid memory; the rate
of deformation D (snapshots, paper eq. 31) comes from ``flow_at_particles`` in
:meth:`~CoupledStepper.particle_fields`, one row of the gradient at a time.  The step allocates no
grid-sized array: every grid buffer and FFT plan is made in ``__init__`` (tested).  Its cost,
split by these phases, is measured by ``turbagg bench coupled`` (docs/performance.md).
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from turbagg.fluid.grid import BOX_LENGTH

from .forces import FluidForceParams
from .momentum import Reaction
from .settings import CouplingSettings

__all__ = ["CoupledStepper", "CouplingSettings", "check_particle_size", "TIMING_KEYS", "HANDOVER_STATS",
           "PARTICLE_SIZE_LIMIT"]

BOX_VOLUME = BOX_LENGTH ** 3
TIMING_KEYS = ("fluid", "interpolation", "fluid_forces", "collisions", "spreading")
#: d / dx above which :func:`check_particle_size` warns.
PARTICLE_SIZE_LIMIT = 2.0
#: Step statistics of the hand-over (stats key -> key of ``advance_split``'s counts), summed
#: over the particle steps of a fluid step (module docstring).
HANDOVER_STATS = {"handover_added": "added", "frozen_contacts": "frozen_contacts",
                  "missed_contacts": "missed_contacts"}


def check_particle_size(radius, n: int, limit: float = PARTICLE_SIZE_LIMIT) -> float:
    """Warn (``warnings.warn``) when the particle diameter exceeds ``limit`` grid spacings.

    radius : particle radius (scalar or array; the largest counts).   n : grid points per side.
    Returns ``d / dx`` with ``dx = 2 pi / n``.

    The point-particle model evaluates the undisturbed fluid velocity at the centre and puts
    the reaction back as a regularised point force.  Both need the particle small compared
    with the grid: once ``d > 2 dx`` the flow varies across the particle on resolved scales
    (the finite-size, Faxen, corrections the model omits become O(1) at the grid scale), and
    in two-way coupling the particle is larger than the support radius (1.5 dx) of the 3-point
    spreading kernel, so the disturbance it induces on the grid, which the interpolation then
    reads back as "undisturbed" flow, is no longer small.  The paper's largest particles
    (r = 0.04 at N = 128, d = 1.63 dx) pass; its smallest (r = 0.01) have d = 0.41 dx.
    """
    r = float(np.max(radius))
    if not (r > 0.0 and math.isfinite(r)):
        raise ValueError(f"particles.radius must be finite and > 0, got {r}")
    dx = BOX_LENGTH / int(n)
    ratio = 2.0 * r / dx
    if ratio > limit:
        warnings.warn(
            f"particles.radius = {r:g}: the diameter {2 * r:g} is {ratio:.2f} grid spacings "
            f"(dx = 2 pi / {int(n)} = {dx:.4g}), above {limit:g}; the point-particle model "
            f"(fluid velocity at the centre, point-force reaction) is not valid for particles "
            f"that large; use a finer fluid grid or smaller particles", stacklevel=2)
    return ratio


class CoupledStepper:
    """Advance a fluid state and a DEM system together by fluid steps (module docstring).

    Parameters
    ----------
    solver : turbagg.fluid.solver.FluidSolver (its dt is the fluid step dt_f).
    dem : turbagg.particles.system.DEMSystem in the same 2 pi box; its state, contact law and
        history are advanced in place.
    settings : the :class:`turbagg.coupling.settings.CouplingSettings` (mode, n_p, n_c, models);
        its fields are attributes of the stepper.
    """

    def __init__(self, solver, dem, settings: CouplingSettings):
        c = settings
        self.settings = c
        self.handover = c.handover
        self.n_p, self.n_c = int(c.particle_substeps), int(c.collision_substeps)
        phi_radius_factor = c.phi_radius_factor
        n = dem.n_particles  # the whole set's (it may be spread over MPI ranks)
        if abs(dem.box - BOX_LENGTH) > 1e-12 * BOX_LENGTH:
            raise ValueError(f"the particle box side {dem.box} must be the fluid box 2 pi")
        if n and not phi_radius_factor * dem.r_max < 0.5 * BOX_LENGTH:
            raise ValueError(f"phi_radius_factor = {phi_radius_factor} must give a ball smaller than half the box")
        self.solver, self.dem = solver, dem
        # the kernels of the fluid's backend (turbagg.backends); the DEM must run on it too
        if dem.backend is not solver.backend:
            raise ValueError(f"the fluid runs on backend {solver.backend.name!r} and the particles on "
                             f"{dem.backend.name!r}: both must use the same one")
        self._ck, self._pk = solver.backend.coupling, solver.backend.particles
        self.mode, self.substepping = c.mode, c.substepping
        self.two_way = c.mode == "two-way"
        self.interpolation, self.kernel = c.interpolation, c.kernel
        self.lift, self.drag_crowding = bool(c.lift), bool(c.drag_crowding)
        self.phi_radius_factor, self.rho_f = float(phi_radius_factor), float(c.rho_f)
        self.phi_update = c.phi_update
        self.margin_safety = float(c.margin_safety)
        self.dt_f = float(solver.dt)
        self.dt_p = self.dt_f / self.n_p
        self.dt_c = self.dt_p / self.n_c
        self.params = FluidForceParams(self.rho_f * solver.nu, self.rho_f, drag=True,
                                       crowding=self.drag_crowding, torque=True,
                                       saffman=self.lift, magnus=self.lift)
        self.delta_sep = float(dem.contacts.gap) if n else 0.0  # the law's separation gap

        # grid buffers and FFT plans, once (planning may scribble on the buffers).  The fields
        # [u; omega] come from the solver (FluidSolver.physical_fields: the transforms its step
        # needs anyway); the stepper plans only the forward transforms of the reaction (two-way,
        # run concurrently on its workers, pruned with the 2/3 rule like the solver's) and one
        # inverse transform for particle_fields
        fft, grid = solver.fft, solver.grid
        n = self.n = solver.n
        xp = self._xp = solver.xp  # grid arrays live where the fluid state does
        # the fields are this process's block of the grid (all of it but on MPI ranks)
        self._keep = solver.backend.to_device(solver.layout.local(grid.dealias_mask()))
        workers = min(int(solver.fft_workers), 2)
        pruned = solver.dealias == "2/3"
        k_max = grid.k_keep_max
        self._spec1, self._phys1 = fft.empty_spectral(), fft.empty_real()
        self._bwd1 = (fft.plan_backward_truncated(self._spec1, self._phys1, k_max) if pruned
                      else fft.plan_backward(self._spec1, self._phys1))
        self._fields_nm = xp.empty(fft.real_shape + (6,), dtype=fft.real_dtype)
        self._fields = xp.moveaxis(self._fields_nm, -1, 0)  # (6, N, N, N), node-major memory
        if self.two_way:
            self._reaction = Reaction(solver, self.kernel, self.dt_f, self.rho_f, workers, self._spreading())
        self.skin_widenings = 0  # times the look-ahead widened the DEM skin (see _select)
        self._held = None  # the particles as held between steps (see settle)
        self._alloc_particles(dem.n_particles)

    def _spreading(self):
        """The reaction's spreading (:class:`.momentum.Reaction`): None, the backend's."""
        return None

    def before_checkpoint(self) -> None:
        """Called before the run writes a checkpoint: the particles settled (:meth:`settle`)."""
        self.settle()

    def settle(self) -> None:
        """Write the particles held since the last settle back into the DEM system's state and
        contact set (:meth:`turbagg.particles.held.HeldSet.settle`: a copy from the device on a
        GPU, nothing on the CPU), for whoever reads them next; the next step holds them again."""
        if self._held is not None:
            self._held.settle()
            self._held = None

    def _hold(self):
        """The particles held for a step: those of the steps before, unless the DEM system's
        state or contact set was replaced since, or settled."""
        s, cs, ps = self.dem.state, self.dem.contacts, self._held
        if ps is not None and (ps.state is not s or ps.contacts is not cs):
            self.settle()
            ps = None
        return ps if ps is not None else self._pk.hold(s, cs, self._pk.mass_terms(s))

    # ------------------------------------------------------------------ buffers
    def _alloc_particles(self, m):
        self._m = m
        xp = self._xp  # the per-particle arithmetic of a particle step, on the fluid's device
        self._flow = xp.empty((m, 6))
        self._u, self._w = xp.empty((m, 3)), xp.empty((m, 3))
        self._force, self._moment = xp.empty((m, 3)), xp.empty((m, 3))
        self._impulse, self._tmp = xp.empty((m, 3)), xp.empty((m, 3))
        self._slip = xp.empty((m, 3))
        self._x_spread = xp.empty((m, 3))
        self._accel = xp.empty((m, 3))  # the selection's
        self._mask = xp.empty(m, dtype=np.uint8)  # the selection's output, grown by the hand-over

    def _check_shape(self, fluid_state):
        u = fluid_state.u_hat
        shape = (3,) + self.solver.layout.spectral_shape
        if u.shape != shape:
            raise ValueError(f"fluid_state.u_hat must have shape {shape}, got {u.shape}")

    def _check_fluid(self, fluid_state):
        self._check_shape(fluid_state)
        if self.dem.state.n != self._m:  # a new particle set: what was held is not its own
            self._held = None
            self._alloc_particles(self.dem.state.n)

    # ------------------------------------------------------------------ fields
    def _build_fields(self, fluid_state):
        """[u; omega] of the fluid state into the node-major buffer: the solver's own fields
        (``FluidSolver.physical_fields``), which its next step then reuses."""
        phys = self.solver.physical_fields(fluid_state)
        for c0 in (0, 2, 4):
            self._ck.store_pair(phys[c0], phys[c0 + 1], self._fields_nm, c0)

    def _backward(self, x_hat):
        """Normalised inverse transform of the retained modes of one spectrum, on the planned
        buffers, for the interpolation primitives; the result is overwritten by the next call."""
        self._xp.multiply(x_hat, self._keep, out=self._spec1, casting="same_kind")
        self._bwd1()
        return self._phys1

    def _sample(self, x):
        """u, omega at x (the backend's array) from the current fields, into the particle
        buffers."""
        self._ck.interpolate(self._fields, x, self.interpolation, out=self._flow)
        self._xp.copyto(self._u, self._flow[:, :3])
        self._xp.copyto(self._w, self._flow[:, 3:])
        return self._u, self._w

    def _clock(self) -> float:
        """``time.perf_counter()`` once the work queued on the device is done, so that each
        phase's time is its own (a GPU runs kernels after their launch returns)."""
        self.solver.backend.synchronize()
        return time.perf_counter()

    def _up(self, a):
        """The backend's array of the host array ``a`` (``a`` itself on the CPU)."""
        return self.solver.backend.to_device(a)

    def _down(self, a):
        """The host array of the backend's array ``a`` (``a`` itself on the CPU)."""
        return self.solver.backend.to_host(a)

    # ------------------------------------------------------------------ public
    def init_particles_from_fluid(self, fluid_state) -> None:
        """Set v = u(X) and Omega = omega(X)/2 at the particle centres (physics.md [choice]:
        particles start moving and spinning with the fluid)."""
        self.settle()
        self._check_fluid(fluid_state)
        self._build_fields(fluid_state)
        s = self.dem.state
        u, w = self._sample(self._up(s.x))
        s.v[...] = self._down(u)
        s.omega[...] = 0.5 * self._down(w)

    def init_particles_at_rest(self) -> None:
        """Set v = 0 and Omega = 0 (``coupling.initial_velocity = "rest"``)."""
        self.settle()
        s = self.dem.state
        s.v[...] = 0.0
        s.omega[...] = 0.0

    def particle_fields(self, fluid_state) -> dict:
        """Fluid quantities at the particle centres for snapshots and analysis.

        u_fluid (N, 3) velocity;  vorticity_fluid (N, 3);  strain_rate (N,) S = (2 D:D)^(1/2)
        with D the rate of deformation (paper eq. 31, Fig. 9b);  slip (N, 3) v - u.  Built from
        the 12 fields ``[u; grad u]``, one row ``[u_i; grad u_i]`` at a time (12 planned inverse
        FFTs; 4 N^3 float64 arrays held at once, ~67 MB at N = 128; not on the per-step path).
        The particles are settled first (:meth:`settle`).
        """
        self.settle()
        self._check_fluid(fluid_state)
        s = self.dem.state
        flow = self._ck.flow_at_particles(fluid_state.u_hat, self._up(s.x), self.interpolation, self._backward)
        return {"u_fluid": flow.u, "vorticity_fluid": flow.omega, "strain_rate": flow.s,
                "slip": s.v - flow.u}

    def step(self, fluid_state) -> dict:
        """Advance fluid and particles by one fluid step dt_f (module docstring); returns the
        step statistics."""
        timing = self._opening(fluid_state)
        clock = self._clock
        xp = self._xp
        m = self.dem.state.n
        dt_p = self.dt_p
        # the particles in the fluid's arrays, from step to step until settled (turbagg.particles.held)
        t0 = clock()
        ps = self._hold()
        timing["collisions"] += clock() - t0
        radius = ps.radius
        diameter = 2.0 * radius
        force, moment, impulse = self._force, self._moment, self._impulse
        impulse.fill(0.0)
        frac = diss = power = 0.0
        rebuilds = late = 0
        counts = dict.fromkeys(HANDOVER_STATS, 0)
        mid = self.n_p // 2
        phi = None
        held = self.phi_update == "fluid_step"
        for k in range(self.n_p):
            t0 = clock()
            x, v = ps.x, ps.v
            if self.two_way and k == mid:
                xp.copyto(self._x_spread, x)
            u, w = self._sample(x)
            t1 = clock()
            if self.drag_crowding and not (held and k > 0):
                phi = self._ck.local_volume_fraction(x, radius, self.phi_radius_factor)
            self._ck.fluid_forces(self.params, u, w, v, ps.omega, diameter, phi, force=force, moment=moment)
            xp.subtract(u, v, out=self._slip)
            diss += xp.einsum("ij,ij->", force, self._slip)  # summed where they live, read once
            power += xp.einsum("ij,ij->", force, v)
            xp.multiply(force, dt_p, out=self._tmp)
            impulse += self._tmp
            t2 = clock()  # the fluid load (force, moment) is held over the DEM's call
            if self.substepping == "all":
                n_sub = m
                if m:
                    ps.advance_all(self.n_c, self.dt_c, force, moment, reuse_forces=k > 0)
            else:
                forced, n_late = self._select(ps, force)
                rebuilds += forced
                late += n_late
                res = ps.advance_split(self._mask, self.n_c, dt_p, force, moment, reuse_forces=k > 0,
                                       handover=self.handover)
                for key, name in HANDOVER_STATS.items():
                    counts[key] += res[name]
                n_sub = res["substepped"]
            frac += n_sub / m if m else 0.0
            t3 = clock()
            timing["interpolation"] += t1 - t0
            timing["fluid_forces"] += t2 - t1
            timing["collisions"] += t3 - t2
        self._held = ps

        f_p_hat = None
        if self.two_way:
            t0 = clock()
            f_p_hat = self._reaction.force_hat(self._x_spread, impulse)
            timing["spreading"] += clock() - t0
        self._closing(fluid_state, f_p_hat, timing)
        return self._statistics(frac / self.n_p, float(diss), float(power), self._down(impulse.sum(axis=0)), rebuilds,
                                late, counts, timing)

    def _opening(self, fluid_state) -> dict:
        """The start of a step: the state checked and the fields built; the step's timing."""
        self._check_fluid(fluid_state)
        timing = dict.fromkeys(TIMING_KEYS, 0.0)
        t0 = self._clock()
        self._build_fields(fluid_state)
        timing["interpolation"] += self._clock() - t0
        return timing

    def _closing(self, fluid_state, f_p_hat, timing) -> None:
        """The end of a step: the fluid step with the reaction ``f_p_hat`` (None one-way)."""
        t0 = self._clock()
        self.solver.step(fluid_state, f_p_hat, fields_ready=True)
        timing["fluid"] += self._clock() - t0
        self.dem.time += self.dt_f

    def _statistics(self, frac, diss, power, impulse, rebuilds, late, counts, timing) -> dict:
        """The step statistics (module docstring) from the sums over the particle steps
        (``frac``: already their mean)."""
        return {
            "substepped_fraction": frac,
            "drag_dissipation": diss / self.n_p / BOX_VOLUME,
            "power_to_particles": power / self.n_p / BOX_VOLUME,
            "impulse": impulse,
            "list_rebuilds": rebuilds,
            "late_contacts": late,
            **counts,
            "timing": timing,
        }

    # ------------------------------------------------------------------ pieces of a step
    def _select(self, ps, force):
        """Fill self._mask with the particles of the held set ``ps`` to sub-step (.mts) under
        the fluid force ``force``; returns (forced rebuilds, late contacts)."""
        accel = self._accel
        self._xp.divide(force, ps.mass[:, None], out=accel)
        c_s, dt_p = self.margin_safety, self.dt_p
        # the list must cover every particle's free flight over the step, for the selection and
        # for the hand-over's watch (turbagg.particles.handover): with the kinematic bound itself
        # (c_s = 1) at least, whatever margin the selection uses
        rebuilt, widened = ps.cover_flight(accel, dt_p, max(c_s, 1.0), self.delta_sep)
        self.skin_widenings += int(widened)
        pi, pj, bonded = ps.listed_pairs()
        _, late = self._ck.substep_mask(pi, pj, bonded, ps.x, ps.v, accel, ps.radius, self.dem.box, dt_p,
                                        self.delta_sep, c_s, self._mask)
        if not self._pk.evaluated(self.dem.contacts):  # a fresh system: its overlapping pairs were never evaluated
            late = 0
        return int(rebuilt), int(late)
