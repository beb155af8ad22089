"""Pseudo-spectral Navier-Stokes solver, Dizaji & Marshall section 2.2 (eqs. 15-18, 20).

Equations (rho_f = 1, box side 2*pi, triply periodic)::

    du/dt = u x omega - grad(p + |u|^2/2) + nu lap u + f_F + f_P,     div u = 0

in Fourier space, with ``F = u x omega + f_F`` (rotational form, eq. 16) and the projection
``P_ij = delta_ij - k_i k_j / k^2`` (physics.md [fix]: the paper prints the negative; P = I at
k = 0) removing the pressure gradient and enforcing ``k.u_hat = 0`` (eq. 17).

Time stepping (eq. 15), AB2 with the exact viscous integrating factor ``e = exp(-nu k^2 dt)``::

    u_hat^{n+1} = e u_hat^n + dt P [ 3/2 F^n e - 1/2 F^{n-1} e^2 ] + dt e P f_P_hat^n

The factors are evaluated as products of 1-D factors, ``exp(-nu k^2 dt) = e_x e_y e_z`` and
``exp(-2 nu k^2 dt) = e^2`` (kernels.py), which is deterministic and bit-stable.
The first step (``state.rhs_prev is None``) uses explicit Euler with the same integrating factor,
``u_hat^1 = e u_hat^0 + dt e P F^0`` (first order, one step only), and AB2 from the second step.
The particle force ``f_P`` is *not* AB2-extrapolated: it enters with its own Euler weight
``dt e`` so that the fluid momentum (k = 0, where e = 1 and P = I) changes over a step by exactly
``dt f_P_hat(0)``, the impulse the particles gave up (physics.md section 3).  ``rhs_prev``
stores only ``P F^n = P [u x omega + f_F]^n``.

Nonlinear term: ``u`` and ``omega = curl u`` are dealiased in spectral space, transformed to
physical space (6 c2r FFTs), ``u x omega`` is formed pointwise and transformed back (3 r2c FFTs):
9 transforms a step.  Its k = 0 component is set to exactly 0: ``<u x omega> = <-div(uu) +
grad(|u|^2/2)> = 0`` in a periodic box, so only round-off would change the mean momentum.
``f_P_hat`` is truncated to the retained modes like everything else (the state stays in the
dealiased subspace; k = 0 is always retained).

The solver owns FFT plans and work buffers but no state: two solvers coexist in one process and
a :class:`FluidState` can be stepped by any solver built with the same parameters.  Its kernels,
FFTs and arrays come from a backend (:mod:`turbagg.backends`; the CPU one by default).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from turbagg.backends import get_backend

from . import diagnostics as diag
from .executor import ComponentExecutor, split
from .fft import default_threads
from .forcing import forcing_coefficient
from .grid import Grid
from .records import Modes, StepFactors


class FluidInstabilityError(FloatingPointError):
    """A non-finite value appeared in the fluid state (blow-up, usually dt too large)."""

    def __init__(self, step: int, t: float, quantity: str):
        self.step = step
        self.t = t
        self.quantity = quantity
        super().__init__(f"fluid solution is not finite at step {step}, t = {t:.6g}: "
                         f"{quantity} (check the CFL number and dt)")


@dataclass
class FluidState:
    """Plain fluid state.

    u_hat : (3, N, N, N//2+1) complex, ``FFT(u)/N^3``; ``u_hat[:, 0, 0, 0]`` is the mean velocity.
    rhs_prev : same shape, ``P F^{n}`` of the previous step (AB2 history; its entries on
        discarded modes are never read or written), ``None`` before the first step.
    t : simulated time.   step : number of steps taken.
    """

    u_hat: np.ndarray
    rhs_prev: np.ndarray | None = None
    t: float = 0.0
    step: int = 0

    def copy(self) -> "FluidState":
        return copy.deepcopy(self)


class FluidSolver:
    """Pseudo-spectral DNS in a 2*pi periodic box (see module docstring for the scheme).

    Parameters
    ----------
    n : grid points per side (even, >= 8).        nu : kinematic viscosity.    dt : time step.
    dealias : ``"2/3"`` (default) or ``"none"`` (Nyquist planes still removed, see grid.py).
    dtype : ``"float64"`` or ``"float32"``.
    forcing_power : P of the linear forcing (eq. 18 with physics.md's fix); 0 disables it.
    k_f : forcing band 0 < |k| < k_f (strict).
    fft : FFT backend name (``"auto"``, ``"pyfftw"``, ``"scipy"``, ``"numpy"``).
    threads : FFT threads of the step; default ``os.cpu_count()``.  The kernels run on the
        backend's threads, set once per run (``Backend.set_threads``).  With pyFFTW and
        threads >= 2 the transforms of different components run on 2 concurrent workers, each
        FFTW plan with threads // 2 threads (robust when a core is shared, see executor.py);
        the FFT plans, and so the round-off, depend on threads // 2, so resume with the same
        thread count and wisdom.
    wisdom : FFTW wisdom from :meth:`export_wisdom` of an earlier run, imported before planning
        so a resumed run re-uses exactly the same FFT plans (bit-for-bit restarts).
    backend : the :class:`turbagg.backends.Backend` giving kernels and FFTs (default: CPU).
    """

    def __init__(self, n: int, nu: float, dt: float, *, dealias: str = "2/3",
                 dtype: str = "float64", forcing_power: float = 0.0, k_f: float = 5.0,
                 fft: str = "auto", threads: int | None = None, wisdom=None, backend=None):
        self.backend = backend or get_backend("cpu")
        self._k = self.backend.fluid
        self.xp = self.backend.xp
        self.to_host, dev = self.backend.to_host, self.backend.to_device
        self.grid = grid = Grid(n, dtype, dealias)
        if not (nu >= 0.0 and np.isfinite(nu)):
            raise ValueError(f"nu must be finite and >= 0, got {nu}")
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        if not forcing_power >= 0.0:
            raise ValueError(f"forcing_power must be >= 0, got {forcing_power}")
        if not k_f > 0.0:
            raise ValueError(f"k_f must be > 0, got {k_f}")
        self.n, self.nu, self.dt = grid.n, float(nu), float(dt)
        self.dealias, self.dtype = dealias, grid.dtype
        self.forcing_power, self.k_f = float(forcing_power), float(k_f)
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        # public FFTs (all threads per plan) for callers that transform fields themselves
        make_fft = self.backend.make_fft
        self.fft = make_fft(fft, n, grid.dtype, self.threads, wisdom)
        # pyFFTW: two workers run different components' transforms concurrently, each plan
        # with threads // 2 FFTW threads (executor.py says why); other libraries thread inside;
        # the step's own plans use threads // fft_workers each
        self.fft_workers = 2 if (self.threads >= 2 and self.fft.name == "pyfftw") else 1
        self._step_fft = (self.fft if self.fft_workers == 1 else
                          make_fft(fft, n, grid.dtype, self.threads // self.fft_workers))
        self._executor = ComponentExecutor(self.fft_workers)
        rt, ct = grid.real_dtype.type, grid.complex_dtype.type
        # the block of the grid this process holds (the whole grid in a serial run, see layout.py)
        self.layout = layout = self.fft.layout
        sx, sy, sz = layout.spectral_slice

        # kernel constants, cast to the working dtype (float32 runs stay float32), on the device
        self._modes = Modes(dev(grid.kx[sx]), dev(grid.ky[sy]), dev(grid.kz[sz]), dev(grid.keep_x[sx]),
                            dev(grid.keep_y[sy]), int(grid.keep_z[sz].sum()))
        self._weight_z = dev(grid.weight_z[sz])
        ex, ey, ez = [dev(np.exp(-self.nu * self.dt * k.astype(np.float64) ** 2).astype(grid.real_dtype))
                      for k in (grid.kx[sx], grid.ky[sy], grid.kz[sz])]
        self._factors = StepFactors(ex, ey, ez, rt(1.0 / float(grid.n) ** 3), rt(self.dt), rt(1.5 * self.dt),
                                    rt(0.5 * self.dt))
        self._iu = ct(1j)
        self._kf2 = self.k_f ** 2

        # work buffers: 6 spectral c2r inputs, 6 real (u, omega), 3 real (u x omega), 3 spectral
        # r2c outputs (kept apart so the c2r inputs keep their zeros, see below)
        self._spec = self._step_fft.empty_spectral(6)
        self._phys = self._step_fft.empty_real(6)
        self._lamb = self._step_fft.empty_real(3)
        self._fhat = self._step_fft.empty_spectral(3)
        if dealias == "2/3":  # band-limited data: pruned transforms (see fft.py)
            k_max = grid.k_keep_max
            b = self._step_fft
            self._bwd = [b.plan_backward_truncated(self._spec[c], self._phys[c], k_max)
                         for c in range(6)]
            self._fwd = [b.plan_forward_truncated(self._lamb[c], self._fhat[c], k_max)
                         for c in range(3)]
            # the pruned c2r never writes kz > k_max of its input: zero it once (after all
            # planning, which scribbles on the buffers) and build_inverse_inputs skips it
            self._nz_end = self._modes.nz_keep
        else:
            b = self._step_fft
            self._bwd = [b.plan_backward(self._spec[c], self._phys[c]) for c in range(6)]
            self._fwd = [b.plan_forward(self._lamb[c], self._fhat[c]) for c in range(3)]
            self._nz_end = layout.spectral_shape[2]
        self._spec[...] = 0
        self._bwd_groups = split(self._bwd, self.fft_workers)
        self._fwd_groups = split(self._fwd, self.fft_workers)
        self._out_plan = None  # full c2r for output of arbitrary fields, planned on demand
        self._fields_of = None  # (id(state), step) whose [u; omega] _phys holds
        self._diag_cache = None
        self._shell = None  # the grid's shell indices (host) and their count, for spectrum()
        self._finite_idx = None  # the local indices of check_finite's low-wavenumber block

    # ------------------------------------------------------------------ state handling
    def make_state(self, u_hat: np.ndarray, t: float = 0.0, step: int = 0) -> FluidState:
        """A fresh state from a velocity spectrum (NumPy, the whole grid): cast, truncated to
        the retained modes, projected onto k.u_hat = 0 (exactly solenoidal fields are
        unchanged) and moved to the backend's arrays (this process's block of it). In a
        distributed run rank 0's ``u_hat`` counts and is sent out in blocks; the other ranks may
        pass None."""
        u = None
        if self.layout.rank == 0:
            shape = (3,) + self.grid.spectral_shape
            if u_hat.shape != shape:
                raise ValueError(f"u_hat must have shape {shape}, got {u_hat.shape}")
            u = np.array(self.to_host(u_hat), dtype=self.grid.complex_dtype, order="C", copy=True)
            u *= self.grid.dealias_mask()
            kx, ky, kz = self.grid.k_vectors()
            k2 = self.grid.k2()
            k2[0, 0, 0] = 1
            s = (kx * u[0] + ky * u[1] + kz * u[2]) / k2
            u[0] -= kx * s
            u[1] -= ky * s
            u[2] -= kz * s
        return FluidState(u_hat=self.backend.to_device(self.layout.scatter(u)), rhs_prev=None, t=float(t),
                          step=int(step))

    def restore_state(self, u_hat: np.ndarray, rhs_prev: np.ndarray | None, t: float, step: int) -> FluidState:
        """The state of a checkpoint's arrays (NumPy, the whole grid, any backend and any
        number of ranks wrote them), as they are, on the backend's arrays (see
        :meth:`host_arrays`). In a distributed run rank 0's arrays count and are sent out in
        blocks; the other ranks may pass None."""
        def dev(a):
            return self.backend.to_device(self.layout.scatter(a))
        has_rhs = self.layout.bcast(rhs_prev is not None)
        state = FluidState(u_hat=dev(u_hat), rhs_prev=dev(rhs_prev) if has_rhs else None, t=t, step=step)
        self._check_state(state)
        return state

    def host_arrays(self, state: FluidState, root: bool = False) -> dict[str, np.ndarray]:
        """``u_hat`` and (after the first step) ``rhs_prev`` of ``state`` as NumPy arrays, what
        a checkpoint stores and :meth:`restore_state` takes back bit for bit (the whole grid, on
        every rank of a distributed run, or with ``root`` on rank 0 only: None on the others)."""
        out = {"u_hat": self._gather(state.u_hat, root=root)}
        if state.rhs_prev is not None:
            out["rhs_prev"] = self._gather(state.rhs_prev, root=root)
        return out

    def _gather(self, a, spectral: bool = True, root: bool = False) -> np.ndarray:
        """The whole-grid NumPy array of a field this process holds its block of."""
        return self.layout.gather(self.to_host(a), spectral, root)

    def _check_state(self, state: FluidState):
        shape = (3,) + self.layout.spectral_shape
        u = state.u_hat
        if u.shape != shape or u.dtype != self.grid.complex_dtype or not u.flags.c_contiguous:
            raise ValueError(f"state.u_hat must be C-contiguous {self.grid.complex_dtype} of "
                             f"shape {shape}, got {u.dtype} {u.shape}")
        r = state.rhs_prev
        if r is not None and (r.shape != shape or r.dtype != u.dtype or not r.flags.c_contiguous):
            raise ValueError(f"state.rhs_prev must match u_hat, got {r.dtype} {r.shape}")

    # ------------------------------------------------------------------ time step
    def forcing_coefficient(self, state: FluidState) -> float:
        """C = P/(2 E_low) from the current u_hat (0 without forcing)."""
        if self.forcing_power == 0.0:
            return 0.0
        return forcing_coefficient(self.forcing_power, self._e_low(state.u_hat))

    def _e_low(self, u_hat) -> float:
        return self.layout.sum(self._k.low_mode_energy(u_hat, self._modes, self._weight_z, self._kf2))

    def physical_fields(self, state: FluidState) -> np.ndarray:
        """[u; omega] of ``state`` on the grid, (6, N, N, N) in the solver's real dtype: the
        step's own six inverse transforms of the retained modes (pruned under the 2/3 rule),
        i.e. exactly the fields the next :meth:`step` of ``state`` forms u x omega from.

        Returns a read-only view of the solver's buffer, valid until its next step or call.
        Then ``step(state, ..., fields_ready=True)`` reuses them instead of transforming again
        (the coupling samples them at the particles: six transforms per fluid step saved).
        """
        self._check_state(state)
        self._inverse(state.u_hat)
        self._fields_of = (id(state), state.step)
        view = self._phys.view()
        if isinstance(view, np.ndarray):  # device arrays have no read-only flag
            view.flags.writeable = False
        return view

    def _inverse(self, u_hat):
        self._k.build_inverse_inputs(u_hat, self._modes, self._nz_end, self._iu,
                                     self._spec)
        self._executor.run(self._bwd_groups)

    def step(self, state: FluidState, f_p_hat: np.ndarray | None = None, *,
             fields_ready: bool = False) -> FluidState:
        """Advance ``state`` by one step dt in place (eq. 15) and return it.

        f_p_hat : optional particle force per unit mass, (3, N, N, N//2+1), same normalisation
            as u_hat; applied with weight dt e (not extrapolated), retained modes only.
        fields_ready : the caller got :meth:`physical_fields` of this state since its last
            step and did not change u_hat: reuse them (the same numbers; ValueError if they
            belong to another state or step).
        Does not check for NaN itself: call :meth:`check_finite` at the cadence you want.
        """
        self._check_state(state)
        if fields_ready and self._fields_of != (id(state), state.step):
            raise ValueError("fields_ready=True needs physical_fields() of this state at this "
                             "step first")
        u_hat = state.u_hat
        has_fp = f_p_hat is not None
        if has_fp:
            if f_p_hat.shape != u_hat.shape:
                raise ValueError(f"f_p_hat must have shape {u_hat.shape}, got {f_p_hat.shape}")
            fp = self.xp.ascontiguousarray(self.xp.asarray(f_p_hat), dtype=u_hat.dtype)
        else:
            fp = self._fhat  # placeholder, not read (an array no other argument aliases that is written)
        c_force = self.grid.real_dtype.type(self.forcing_coefficient(state))
        # nothing may raise between here and the end of the step (the state is mutated)
        first = state.rhs_prev is None
        if first:
            state.rhs_prev = self.xp.zeros_like(u_hat)

        self._fields_of = None  # the step leaves _phys belonging to no state
        k = self._k
        if not fields_ready:
            self._inverse(u_hat)
        k.cross_product(self._phys, self._lamb)
        self._executor.run(self._fwd_groups)
        k.spectral_update(u_hat, self._fhat, state.rhs_prev, fp, has_fp, first, self._modes, self._factors,
                          c_force, self._kf2)
        state.t = state.t + self.dt
        state.step += 1
        return state

    def check_finite(self, state: FluidState) -> None:
        """Raise :class:`FluidInstabilityError` if the state holds a non-finite value.

        Cheap: inspects only the low-wavenumber block (|k_i| <= 2) of u_hat and rhs_prev, and
        t.  A NaN/Inf in any retained mode reaches every
        retained mode within one step (the FFTs mix all modes), so checking after each step
        catches a blow-up at most one step late.  In a distributed run each rank inspects the
        part of that block it holds, and all ranks raise together.
        """
        if self._finite_idx is None:
            low = np.r_[0:3, self.n - 2:self.n]
            sx, sy, _ = self.layout.spectral_slice
            self._finite_idx = [self.xp.asarray(low[(low >= s.start) & (low < s.stop)] - s.start)
                                for s in (sx, sy)]
        ix, iy = self._finite_idx
        for name, a in (("u_hat", state.u_hat), ("rhs_prev", state.rhs_prev)):
            if a is None:
                continue
            block = a[:, ix][:, :, iy][..., :3]
            if self.layout.max(int(not bool(self.xp.isfinite(block).all()))):
                raise FluidInstabilityError(state.step, state.t, f"{name} has NaN/Inf")
        if not np.isfinite(state.t):
            raise FluidInstabilityError(state.step, state.t, "time t")

    # ------------------------------------------------------------------ fields
    def _to_physical(self, fields_hat) -> np.ndarray:
        """The backward transforms of ``fields_hat`` (m, N, N, N//2+1; this process's block of
        them), on the backend's arrays (the block of the grid points this process holds)."""
        if self._out_plan is None:
            spec, phys = self.fft.empty_spectral(), self.fft.empty_real()
            self._out_plan = (spec, phys, self.fft.plan_backward(spec, phys))
        spec, phys, run = self._out_plan
        m = fields_hat.shape[0]
        out = self.xp.empty((m,) + self.layout.real_shape, dtype=self.grid.real_dtype)
        fields_hat = self.xp.asarray(fields_hat)  # a device array is not copied
        for c in range(m):
            spec[...] = fields_hat[c]
            run()
            out[c] = phys
        return out

    def velocity(self, state: FluidState, root: bool = False) -> np.ndarray:
        """Physical velocity u, (3, N, N, N) real NumPy (the full state, no truncation applied);
        in a distributed run on every rank, or with ``root`` on rank 0 only (None elsewhere)."""
        return self._gather(self._to_physical(state.u_hat), spectral=False, root=root)

    def vorticity_hat(self, state: FluidState) -> np.ndarray:
        """omega_hat = i k x u_hat, (3, N, N, N//2+1), NumPy."""
        kx, ky, kz = self.grid.k_vectors()
        u = self._gather(state.u_hat)
        iu = self._iu
        return np.stack([iu * (ky * u[2] - kz * u[1]),
                         iu * (kz * u[0] - kx * u[2]),
                         iu * (kx * u[1] - ky * u[0])])

    def vorticity(self, state: FluidState) -> np.ndarray:
        """Physical vorticity omega = curl u, (3, N, N, N) real NumPy."""
        return self._gather(self._to_physical(self.layout.local(self.vorticity_hat(state))), spectral=False)

    def cfl(self, state: FluidState) -> float:
        """CFL number ``max_x (|u| + |v| + |w|) dt / dx`` (dx = 2*pi/N), over grid points.

        The sum of the component magnitudes is the usual 3-D advective bound (it exceeds
        ``|u| dt/dx`` along any direction).  Keep it well below 1: AB2 is only weakly stable for
        pure advection and relies on viscous damping at the grid scale.
        """
        return self.layout.max(float(self._k.max_abs_sum(self._to_physical(state.u_hat)))) * self.dt / self.grid.dx

    # ------------------------------------------------------------------ diagnostics
    def energy(self, state: FluidState) -> float:
        """q = <u.u>/2 (Parseval over the half-spectrum with counting weights)."""
        return diag.kinetic_energy(self.grid, self._gather(state.u_hat))

    def spectrum(self, state: FluidState) -> tuple[np.ndarray, np.ndarray]:
        """Shell spectrum (k, e(k)), k = 0 .. round(sqrt(3) N/2), sum e = q (NumPy). The modal
        energies are computed where the state lives and summed into shells on the host: a
        GPU's weighted ``bincount`` adds with atomics, in an order that changes from run to
        run, and the host's sums are the same bits on every backend's modal energies."""
        _, _, weights = self._diagnostic_arrays()
        if self._shell is None:
            shell = self.grid.shell_index()
            self._shell = (self.layout.local(shell), int(shell.max()) + 1)
        shell, n_shells = self._shell
        e = self.to_host(diag.mode_energy(self.grid, state.u_hat, weights))
        k, e = diag.shell_sums(e, shell, n_shells)
        return k, self.layout.sum(e)

    def diagnostics(self, state: FluidState) -> dict:
        """q, epsilon, u0, l0, lambda, eta, re_lambda, re_lambda_q, t_l, tau_eta, u_eta, e_low,
        power_in, forcing_c, e_mean, mean_velocity (3,), t, step (physics.md section 1).

        ``power_in`` is the power injected by the linear forcing, ``<u.f_F> = sum_k
        Re(u_hat* . f_F_hat) = 2 C E_low`` (= forcing_power by construction); ``e_mean`` is the
        energy of the k = 0 mode (included in q).  Floats except mean_velocity.
        """
        g = self.grid
        k2, band, weights = self._diagnostic_arrays()
        e = diag.mode_energy(g, state.u_hat, weights)  # the sums run where the state lives
        total = self.layout.sum
        q = total(float(e.sum()))
        eps = total(float(2.0 * self.nu * (k2 * e).sum()))
        out = diag.turbulence_scales(q, eps, self.nu)
        e_low = total(float(e[band].sum()))
        c = self.forcing_coefficient(state)
        origin = self.layout.owns_origin()  # the k = 0 mode, on one rank (the sums add zeros)
        out.update({
            "e_low": e_low,
            "forcing_c": c,
            "power_in": 2.0 * c * e_low,
            "e_mean": total(float(e[0, 0, 0]) if origin else 0.0),
            "mean_velocity": self.mean_mode(state).real.copy(),
            "t": float(state.t),
            "step": int(state.step),
        })
        return out

    def _diagnostic_arrays(self):
        """|k|^2 (float64), the forced band and the counting weights, built once, on the
        backend's arrays."""
        if self._diag_cache is None:
            g = self.grid
            k2 = g.k2().astype(np.float64)
            def dev(a):
                return self.backend.to_device(self.layout.local(a))
            self._diag_cache = (dev(k2), dev((k2 > 0) & (k2 < self._kf2) & g.dealias_mask()),
                                dev(g.weights().astype(np.float64)))
        return self._diag_cache

    def mean_mode(self, state: FluidState) -> np.ndarray:
        """``u_hat[:, 0, 0, 0]``, the mean velocity (3,) complex NumPy, on every rank of a
        distributed run (the rank holding k = 0 has it; the sum adds zeros)."""
        if self.layout.owns_origin():
            return self.layout.sum(np.array(self.to_host(state.u_hat[:, 0, 0, 0]), dtype=np.complex128))
        return self.layout.sum(np.zeros(3, dtype=np.complex128))

    def export_wisdom(self):
        """FFT planner wisdom to hand to a resumed run (see turbagg.fluid.fft)."""
        return self.fft.export_wisdom()

    def __repr__(self):
        return (f"FluidSolver(n={self.n}, nu={self.nu}, dt={self.dt}, dealias={self.dealias!r}, "
                f"dtype={self.dtype!r}, forcing_power={self.forcing_power}, k_f={self.k_f}, "
                f"fft={self.fft.name!r}, threads={self.threads})")
