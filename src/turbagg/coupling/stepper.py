"""The coupled multiple-time-step loop: one fluid step with particle and collision sub-steps
(Dizaji & Marshall section 2.1 and section 3, after Marshall 2009; physics.md section 3).

Three time levels, ``dt_f > dt_p = dt_f / n_p > dt_c = dt_p / n_c`` (paper: 0.005, 10, 40).
One call of :meth:`CoupledStepper.step` advances fluid and particles by ``dt_f``:

1. *Fields.*  ``u`` and ``omega = curl u`` on the grid from the retained modes of u_hat^n (6
   inverse FFTs planned once on the stepper's own buffers; as in the solver, pruned with the
   2/3 rule and run on its FFT workers two components at a time), stored node-major for the
   gather.  The fluid is frozen at t^n over the whole fluid step (physics.md section 3).
2. *Particle steps*, ``n_p`` times ``dt_p``.  Each interpolates u and omega to the particle
   centres, computes the local volume fraction phi (when ``drag_crowding``) and the fluid force
   and torque once (Di Felice drag, viscous torque, Saffman and Magnus lift when ``lift``;
   :mod:`.forces`) and holds them fixed over the step.  The particles in contact, or whose
   gap could close within the step, together with their whole contact cluster, take ``n_c``
   collision sub-steps of ``dt_c`` (one DEM ``advance`` on that subset); all others take one
   step of ``dt_p`` (they have no contact by construction).  The criterion, its margin
   ``c_s (|v_i - v_j| + |a_i - a_j| dt_p / 2) dt_p + delta_sep`` and why the set is closed
   under contacts are in :mod:`.mts`.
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
5. *Fluid.*  ``solver.step(state, f_p_hat)``; one-way passes ``None``, so the fluid is
   bit-for-bit the particle-free run.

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
    timing               wall seconds: ``fluid`` (solver.step), ``interpolation`` (the 6
                         inverse FFTs and the gathers), ``fluid_forces`` (phi, forces,
                         impulse, statistics), ``collisions`` (selection and DEM advance),
                         ``spreading`` (spreading and the 3 forward FFTs); their sum is the
                         step.

State: the stepper keeps no state from one step to the next (fields, forces and the selection
are rebuilt every step from the fluid state and the DEM system), so a checkpoint of the fluid
state (u_hat, rhs_prev, t, step), the particle state and the DEM contact history continues
bit-for-bit in a fresh stepper (tests/unit/test_coupling_stepper.py); there is no
get_state/set_state.  The look-ahead check may rebuild the DEM neighbour list or widen its skin
(``SKIN_GROWTH``): neither changes any result (a listed pair out of reach contributes exact
zeros to the contact sums), so a restarted run with the original skin stays bit-for-bit.

Why 6 fields and not the 12 ``[u; grad u]`` of ``velocity_gradient_fields``: the fluid forces
need u and omega only, so the step does half the transforms, gathers half the data and holds
half the grid memory; the rate of deformation D (snapshots, paper eq. 31) comes from
``velocity_gradient_fields`` in :meth:`~CoupledStepper.particle_fields`.  The step allocates no
grid-sized array: every grid buffer and FFT plan is made in ``__init__`` (tested).

Cost (N = 128, 46,656 particles on the paper's lattice, no contacts yet, two-way, 2 threads on
the 2-core development machine while other jobs ran, load average 2-4; medians of 5 steps):
lagrange4 1.4 s per fluid step (fluid 0.24, fields and 10 gathers 0.67, of which the 6
transforms ~0.15; phi and forces 0.29, phi ~16 ms per particle step; selection and DEM 0.12;
spreading with its 3 forward transforms 0.07), trilinear 0.63 s.  Uniform sub-stepping
(``"all"``) of the same particles spends 0.58 s per fluid step in the DEM against 0.08 s with
MTS (measured with a 32^3 fluid).
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from turbagg.fluid.executor import ComponentExecutor, split
from turbagg.particles.contact.compose import HIST_FIELDS
from turbagg.particles.contacts import rebuild as rebuild_neighbor_list
from turbagg.particles.integrator import advance

from . import kernels as grid_kernels
from . import mts
from .forces import FluidForceParams, fluid_forces
from .interpolation import get_scheme, interpolate, sample_flow, velocity_gradient_fields
from .spreading import get_kernel, spread_add
from .volume_fraction import local_volume_fraction

__all__ = ["CoupledStepper", "check_particle_size", "MODES", "SUBSTEPPING", "TIMING_KEYS",
           "PARTICLE_SIZE_LIMIT", "MARGIN_SAFETY"]

BOX = 2.0 * math.pi
BOX_VOLUME = BOX ** 3
MODES = ("one-way", "two-way")
#: Which particles take collision sub-steps (numerics as data; key = ``substepping``).
SUBSTEPPING = {
    "adaptive": "contacts, pairs whose gap could close within dt_p, and their clusters (MTS)",
    "all": "every particle, every particle step (uniform dt_c; the reference for MTS)",
}
TIMING_KEYS = ("fluid", "interpolation", "fluid_forces", "collisions", "spreading")
#: d / dx above which :func:`check_particle_size` warns.
PARTICLE_SIZE_LIMIT = 2.0
#: Default safety factor c_s on the kinematic closing distance (see .mts).
MARGIN_SAFETY = 2.0
#: When the look-ahead does not fit in the DEM skin even right after a rebuild, the skin is
#: widened to this many times what is needed, so that the list then lasts a few particle steps
#: (the DEM default, 0.1 r_max, is often below the reach of one particle step: 2 |v| dt_p =
#: 1e-3 at |v| = 1, dt_p = 5e-4).  Counted in ``CoupledStepper.skin_widenings``; it changes no
#: result, only the length of the pair list.
SKIN_GROWTH = 4.0
_BONDED = HIST_FIELDS.index("bonded")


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
    dx = BOX / int(n)
    ratio = 2.0 * r / dx
    if ratio > limit:
        warnings.warn(
            f"particles.radius = {r:g}: the diameter {2 * r:g} is {ratio:.2f} grid spacings "
            f"(dx = 2 pi / {int(n)} = {dx:.4g}), above {limit:g}; the point-particle model "
            f"(fluid velocity at the centre, point-force reaction) is not valid for particles "
            f"that large; use a finer fluid grid or smaller particles", stacklevel=2)
    return ratio


def _positive_int(value, name):
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


class CoupledStepper:
    """Advance a fluid state and a DEM system together by fluid steps (module docstring).

    Parameters
    ----------
    solver : turbagg.fluid.solver.FluidSolver (its dt is the fluid step dt_f).
    dem : turbagg.particles.system.DEMSystem in the same 2 pi box; its state, contact law and
        history are advanced in place.
    mode : ``"one-way"`` or ``"two-way"`` (config ``coupling.mode``).
    particle_substeps, collision_substeps : n_p and n_c (config ``time.*``).
    interpolation : scheme of :mod:`.interpolation` (``"lagrange4"``, ``"trilinear"``).
    kernel : spreading kernel of :mod:`.spreading` (``"roma"``, ``"uniform"``; two-way only).
    lift : Saffman and Magnus lift on.   drag_crowding : Di Felice crowding factor on.
    phi_radius_factor : R_phi / r_p of the local volume fraction (:mod:`.volume_fraction`).
    rho_f : fluid density (mu = rho_f nu; the solver's equations are per unit mass).
    substepping : key of ``SUBSTEPPING``; ``"all"`` is the uniform-dt_c reference.
    margin_safety : the factor c_s of the closing criterion (.mts); below 1 contacts between
        free particles can be missed (kept for tests that show the criterion matters).
    """

    def __init__(self, solver, dem, *, mode: str, particle_substeps: int = 10,
                 collision_substeps: int = 40, interpolation: str = "lagrange4",
                 kernel: str = "roma", lift: bool = True, drag_crowding: bool = True,
                 phi_radius_factor: float = 4.0, rho_f: float = 1.0,
                 substepping: str = "adaptive", margin_safety: float = MARGIN_SAFETY):
        if mode not in MODES:
            raise ValueError(f"coupling mode must be one of {MODES}, got {mode!r}")
        if substepping not in SUBSTEPPING:
            raise ValueError(f"substepping must be one of {sorted(SUBSTEPPING)}, "
                             f"got {substepping!r}")
        self.n_p = _positive_int(particle_substeps, "particle_substeps")
        self.n_c = _positive_int(collision_substeps, "collision_substeps")
        get_scheme(interpolation)
        get_kernel(kernel)
        if not (rho_f > 0.0 and math.isfinite(rho_f)):
            raise ValueError(f"rho_f must be finite and > 0, got {rho_f}")
        if not (margin_safety >= 0.0 and math.isfinite(margin_safety)):
            raise ValueError(f"margin_safety must be finite and >= 0, got {margin_safety}")
        state = dem.state
        if abs(state.box - BOX) > 1e-12 * BOX:
            raise ValueError(f"the particle box side {state.box} must be the fluid box 2 pi")
        if state.n and not (phi_radius_factor > 0.0
                            and phi_radius_factor * float(state.radius.max()) < 0.5 * BOX):
            raise ValueError(f"phi_radius_factor = {phi_radius_factor} must be > 0 and give a "
                             f"ball smaller than half the box")
        self.solver, self.dem = solver, dem
        self.mode, self.substepping = mode, substepping
        self.two_way = mode == "two-way"
        self.interpolation, self.kernel = interpolation, kernel
        self.lift, self.drag_crowding = bool(lift), bool(drag_crowding)
        self.phi_radius_factor, self.rho_f = float(phi_radius_factor), float(rho_f)
        self.margin_safety = float(margin_safety)
        self.dt_f = float(solver.dt)
        self.dt_p = self.dt_f / self.n_p
        self.dt_c = self.dt_p / self.n_c
        self.params = FluidForceParams(self.rho_f * solver.nu, self.rho_f, drag=True,
                                       crowding=self.drag_crowding, torque=True,
                                       saffman=self.lift, magnus=self.lift)
        self.delta_sep = float(dem.contacts.law.separation_gap(state.radius)) if state.n else 0.0

        # grid buffers and FFT plans, once (planning may scribble on the buffers).  Like the
        # solver: transforms of different components run concurrently on its FFT workers, and
        # with the 2/3 rule they are the pruned ones (band-limited data, see fluid/fft.py)
        fft, grid = solver.fft, solver.grid
        n = self.n = solver.n
        self._kx, self._ky, self._kz = mts.wavenumbers(n)
        self._keep_x, self._keep_y = grid.keep_x, grid.keep_y
        self._nz_keep = int(grid.keep_z.sum())
        self._keep = grid.dealias_mask()
        workers = self._workers = min(int(solver.fft_workers), 2)
        self._executor = ComponentExecutor(workers)
        pruned = solver.dealias == "2/3"
        k_max = grid.k_keep_max
        self._spec = [fft.empty_spectral() for _ in range(workers)]
        self._phys = [fft.empty_real() for _ in range(workers)]
        if pruned:
            self._bwd = [fft.plan_backward_truncated(a, b, k_max)
                         for a, b in zip(self._spec, self._phys)]
            self._nz_end = self._nz_keep  # the pruned c2r never writes kz > k_max: zero once
        else:
            self._bwd = [fft.plan_backward(a, b) for a, b in zip(self._spec, self._phys)]
            self._nz_end = grid.spectral_shape[2]
        for a in self._spec:
            a[...] = 0
        self._bwd_groups = [[run] for run in self._bwd]
        self._fields_nm = np.empty((n, n, n, 6), dtype=fft.real_dtype)
        self._fields = np.moveaxis(self._fields_nm, -1, 0)  # (6, N, N, N), node-major memory
        if self.two_way:
            self._fp_hat = fft.empty_spectral(3)
            if fft.real_dtype == np.float64:
                self._density = fft.empty_real(3)
                self._fft_in = self._density
            else:  # spreading accumulates in float64; the transform runs in the solver's dtype
                self._density = np.empty((3, n, n, n), dtype=np.float64)
                self._fft_in = fft.empty_real(3)
            plan = ((lambda a, b: fft.plan_forward_truncated(a, b, k_max)) if pruned
                    else fft.plan_forward)
            self._fwd_groups = split([plan(self._fft_in[c], self._fp_hat[c]) for c in range(3)],
                                     workers)
            self._fp_scale = fft.real_dtype.type(fft.scale / self.rho_f)
        self.skin_widenings = 0  # times the look-ahead widened the DEM skin (see _select)
        self._alloc_particles(state.n)

    # ------------------------------------------------------------------ buffers
    def _alloc_particles(self, m):
        self._m = m
        self._flow = np.empty((m, 6))
        self._u, self._w = np.empty((m, 3)), np.empty((m, 3))
        self._force, self._moment = np.empty((m, 3)), np.empty((m, 3))
        self._impulse, self._tmp = np.empty((m, 3)), np.empty((m, 3))
        self._slip, self._accel = np.empty((m, 3)), np.empty((m, 3))
        self._x_spread = np.empty((m, 3))
        self._mask = np.empty(m, dtype=np.uint8)

    def _check_fluid(self, fluid_state):
        u = fluid_state.u_hat
        shape = (3,) + self.solver.grid.spectral_shape
        if u.shape != shape:
            raise ValueError(f"fluid_state.u_hat must have shape {shape}, got {u.shape}")
        if self.dem.state.n != self._m:
            self._alloc_particles(self.dem.state.n)

    # ------------------------------------------------------------------ fields
    def _build_fields(self, u_hat):
        """[u; omega] of u_hat (its retained modes) on the grid into the node-major buffer:
        6 planned c2r, ``workers`` at a time."""
        w = self._workers
        for c0 in range(0, 6, w):
            for k in range(w):
                mts.spectral_component(u_hat, self._kx, self._ky, self._kz, self._keep_x,
                                       self._keep_y, self._nz_keep, self._nz_end, c0 + k,
                                       self._spec[k])
            self._executor.run(self._bwd_groups)
            if w == 2:
                mts.store_pair(self._phys[0], self._phys[1], self._fields_nm, c0)
            else:
                mts.store_component(self._phys[0], self._fields_nm, c0)

    def _backward(self, x_hat):
        """Normalised inverse transform of the retained modes of one spectrum, on the planned
        buffers, for the interpolation primitives; the result is overwritten by the next call."""
        np.multiply(x_hat, self._keep, out=self._spec[0], casting="same_kind")
        self._bwd[0]()
        return self._phys[0]

    def _sample(self, x):
        """u, omega at x from the current fields, into the particle buffers."""
        interpolate(self._fields, x, self.interpolation, out=self._flow)
        np.copyto(self._u, self._flow[:, :3])
        np.copyto(self._w, self._flow[:, 3:])
        return self._u, self._w

    # ------------------------------------------------------------------ public
    def init_particles_from_fluid(self, fluid_state) -> None:
        """Set v = u(X) and Omega = omega(X)/2 at the particle centres (physics.md [choice]:
        particles start moving and spinning with the fluid)."""
        self._check_fluid(fluid_state)
        self._build_fields(fluid_state.u_hat)
        s = self.dem.state
        u, w = self._sample(s.x)
        s.v[...] = u
        s.omega[...] = 0.5 * w

    def particle_fields(self, fluid_state) -> dict:
        """Fluid quantities at the particle centres for snapshots and analysis.

        u_fluid (N, 3) velocity;  vorticity_fluid (N, 3);  strain_rate (N,) S = (2 D:D)^(1/2)
        with D the rate of deformation (paper eq. 31, Fig. 9b);  slip (N, 3) v - u.  Built from
        the 12 fields ``[u; grad u]`` (12 planned inverse FFTs and 12 N^3 float64 arrays, ~200
        MB at N = 128; not on the per-step path).
        """
        self._check_fluid(fluid_state)
        s = self.dem.state
        grad = velocity_gradient_fields(fluid_state.u_hat, self._backward)
        flow = sample_flow(grad, s.x, self.interpolation)
        return {"u_fluid": flow.u, "vorticity_fluid": flow.omega, "strain_rate": flow.s,
                "slip": s.v - flow.u}

    def step(self, fluid_state) -> dict:
        """Advance fluid and particles by one fluid step dt_f (module docstring); returns the
        step statistics."""
        self._check_fluid(fluid_state)
        dem, s, cs = self.dem, self.dem.state, self.dem.contacts
        timing = dict.fromkeys(TIMING_KEYS, 0.0)
        clock = time.perf_counter

        t0 = clock()
        self._build_fields(fluid_state.u_hat)
        timing["interpolation"] += clock() - t0

        m = s.n
        dt_p = self.dt_p
        diameter = 2.0 * s.radius
        mass = s.mass
        force, moment, impulse = self._force, self._moment, self._impulse
        impulse.fill(0.0)
        frac = diss = power = 0.0
        rebuilds = 0
        mid = self.n_p // 2
        for k in range(self.n_p):
            if self.two_way and k == mid:
                np.copyto(self._x_spread, s.x)
            t0 = clock()
            u, w = self._sample(s.x)
            t1 = clock()
            phi = (local_volume_fraction(s.x, s.radius, self.phi_radius_factor)
                   if self.drag_crowding else None)
            fluid_forces(self.params, u, w, s.v, s.omega, diameter, phi, force=force,
                         moment=moment)
            np.subtract(u, s.v, out=self._slip)
            diss += float(np.einsum("ij,ij->", force, self._slip))
            power += float(np.einsum("ij,ij->", force, s.v))
            np.multiply(force, dt_p, out=self._tmp)
            impulse += self._tmp
            t2 = clock()
            if self.substepping == "all":
                n_sub = m
                if m:
                    advance(s, None, self.n_c, self.dt_c, force, moment, cs)
            else:
                n_sub, forced = self._select(s, cs, force, mass)
                rebuilds += forced
                sub = self._mask.view(np.bool_)
                if n_sub:
                    advance(s, sub, self.n_c, self.dt_c, force, moment, cs)
                if n_sub < m:
                    advance(s, ~sub, 1, dt_p, force, moment, cs)
            frac += n_sub / m if m else 0.0
            t3 = clock()
            timing["interpolation"] += t1 - t0
            timing["fluid_forces"] += t2 - t1
            timing["collisions"] += t3 - t2

        f_p_hat = None
        if self.two_way:
            t0 = clock()
            f_p_hat = self._reaction(impulse)
            timing["spreading"] += clock() - t0
        t0 = clock()
        self.solver.step(fluid_state, f_p_hat)
        timing["fluid"] += clock() - t0
        dem.time += self.dt_f
        return {
            "substepped_fraction": frac / self.n_p,
            "drag_dissipation": diss / self.n_p / BOX_VOLUME,
            "power_to_particles": power / self.n_p / BOX_VOLUME,
            "impulse": impulse.sum(axis=0),
            "list_rebuilds": rebuilds,
            "timing": timing,
        }

    # ------------------------------------------------------------------ pieces of a step
    def _select(self, s, cs, force, mass):
        """Fill self._mask with the particles to sub-step (.mts); returns (count, forced
        rebuilds)."""
        accel = self._accel
        np.divide(force, mass[:, None], out=accel)
        c_s, dt_p = self.margin_safety, self.dt_p
        forced = 0
        total, reach = mts.lookahead(s.x, cs.nlist.x_ref, s.v, accel, s.box, dt_p, c_s)
        if total >= 0.5 * (cs.gap + cs.skin - self.delta_sep):
            need = 2.0 * reach + self.delta_sep - cs.gap
            if cs.skin <= need:  # physics-neutral (a longer pair list), counted
                cs.skin = SKIN_GROWTH * need
                self.skin_widenings += 1
            rebuild_neighbor_list(cs, s)
            forced = 1
        nl = cs.nlist
        mts.substep_mask(nl.pi, nl.pj, cs.hist[:, _BONDED], s.x, s.v, accel, s.radius, s.box,
                         dt_p, self.delta_sep, c_s, self._mask)
        return int(np.count_nonzero(self._mask)), forced

    def _reaction(self, impulse):
        """f_p_hat of the reaction -impulse/dt_f spread at the mid-step positions (valid on the
        retained modes, the only ones the solver reads; with the 2/3 rule the pruned forward
        transform leaves partial sums elsewhere)."""
        grid_kernels.fill_zero(self._density)
        if self._m:
            spread_add(self._density, self._x_spread, impulse, self.kernel,
                       scale=-1.0 / self.dt_f)
        if self._fft_in is not self._density:
            np.copyto(self._fft_in, self._density, casting="same_kind")
        self._executor.run(self._fwd_groups)
        self._fp_hat *= self._fp_scale
        return self._fp_hat
