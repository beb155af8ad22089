"""FluidSolver: invariants (div u = 0, mean momentum), exact decaying solutions, forcing power,
particle-force momentum, bit-for-bit restarts (in process and across processes), float32."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from turbagg.fluid import initial
from turbagg.fluid.solver import FluidInstabilityError, FluidSolver, FluidState

N = 16


def _solver(**kw):
    p = dict(n=N, nu=0.02, dt=0.01, threads=2)
    p.update(kw)
    return FluidSolver(p.pop("n"), p.pop("nu"), p.pop("dt"), **p)


def _random_state(s, seed=5, energy=0.5, k_peak=3.0):
    return FluidState(u_hat=initial.random_field(s.grid, seed, energy, k_peak))


def _divergence(s, u_hat):
    kx, ky, kz = s.grid.k_vectors()
    div = np.abs(kx * u_hat[0] + ky * u_hat[1] + kz * u_hat[2])
    return div.max() / (np.sqrt(s.grid.k2().max()) * np.abs(u_hat).max())


@pytest.mark.parametrize("power", [0.0, 0.2])
def test_divergence_free_every_step(power):
    s = _solver(forcing_power=power, k_f=3.0)
    st = _random_state(s)
    assert _divergence(s, st.u_hat) < 1e-15
    for _ in range(15):
        s.step(st)
        assert _divergence(s, st.u_hat) < 1e-14
        assert _divergence(s, st.rhs_prev) < 1e-14


def test_parseval_physical_vs_spectral():
    s = _solver()
    st = _random_state(s)
    for _ in range(3):
        s.step(st)
    u = s.velocity(st)
    e_phys = 0.5 * float(np.mean((u.astype(np.float64) ** 2).sum(axis=0)))
    assert abs(s.energy(st) - e_phys) <= 1e-13 * e_phys
    d = s.diagnostics(st)
    assert d["q"] == pytest.approx(s.energy(st), rel=1e-14)
    k, e = s.spectrum(st)
    assert e.sum() == pytest.approx(d["q"], rel=1e-13)
    w = s.vorticity(st)
    kk2 = s.grid.k2()
    ens_spec = float((s.grid.weights() * kk2 * (np.abs(st.u_hat) ** 2).sum(axis=0)).sum())
    assert 0.5 * float(np.mean((w ** 2).sum(axis=0))) == pytest.approx(0.5 * ens_spec, rel=1e-12)
    assert d["epsilon"] == pytest.approx(s.nu * ens_spec, rel=1e-12)  # eps = nu <|omega|^2>


@pytest.mark.parametrize("dealias", ["2/3", "none"])
@pytest.mark.parametrize("k", [1, 2])
def test_abc_decays_exactly(k, dealias):
    s = _solver(nu=0.05, dt=0.02, dealias=dealias)
    u0 = initial.abc(s.grid, k=k, A=1.0, B=0.7, C=0.4)
    st = FluidState(u_hat=u0.copy())
    for _ in range(50):
        s.step(st)
    expect = u0 * np.exp(-s.nu * k * k * st.t)
    err = np.abs(st.u_hat - expect).max() / np.abs(expect).max()
    assert err < 1e-13


def test_taylor_green_2d_decays_exactly():
    s = _solver(nu=0.05, dt=0.02)
    u0 = initial.taylor_green_2d(s.grid)
    st = FluidState(u_hat=u0.copy())
    e0 = s.energy(st)
    for _ in range(50):
        s.step(st)
    expect = u0 * np.exp(-2 * s.nu * st.t)
    assert np.abs(st.u_hat - expect).max() / np.abs(expect).max() < 1e-13
    assert s.energy(st) == pytest.approx(e0 * np.exp(-4 * s.nu * st.t), rel=1e-13)


def test_forcing_injects_exactly_p_every_step():
    p, k_f = 0.3, 3.0
    forced = _solver(forcing_power=p, k_f=k_f)
    free = _solver(forcing_power=0.0, k_f=k_f)
    st = _random_state(forced)
    g = forced.grid
    k2 = g.k2()
    band = (k2 > 0) & (k2 < k_f ** 2)
    assert band.sum() > 0
    for _ in range(8):
        a, b = st.copy(), st.copy()
        forced.step(a)
        free.step(b)
        # P F differs only by the forcing term f_F = C u_hat^n on the band
        f_f = a.rhs_prev - b.rhs_prev
        assert np.all(f_f[:, ~band] == 0)
        power = float((g.weights() * (np.conj(st.u_hat) * f_f).real.sum(axis=0)).sum())
        assert power == pytest.approx(p, rel=1e-12)
        assert forced.diagnostics(st)["power_in"] == pytest.approx(p, rel=1e-14)
        st = a


def test_forcing_without_low_mode_energy_raises():
    s = _solver(forcing_power=0.1, k_f=1.5)
    st = FluidState(u_hat=initial.abc(s.grid, k=2))
    with pytest.raises(ValueError, match="E_low"):
        s.step(st)


def _with_mean(s, mean=(0.1, -0.2, 0.3)):
    st = _random_state(s)
    st.u_hat[:, 0, 0, 0] = mean
    return st


def test_mean_momentum_unchanged_without_particle_force():
    s = _solver(forcing_power=0.2, k_f=3.0)
    st = _with_mean(s)
    m0 = st.u_hat[:, 0, 0, 0].copy()
    for _ in range(20):
        s.step(st)
    np.testing.assert_array_equal(st.u_hat[:, 0, 0, 0], m0)


def test_uniform_particle_force_changes_momentum_by_dt_fp():
    s = _solver(forcing_power=0.2, k_f=3.0)
    st = _with_mean(s)
    ref = st.copy()
    fp = np.zeros_like(st.u_hat)
    fp[:, 0, 0, 0] = (0.5, -1.25, 2.0)
    for i in range(5):
        m = st.u_hat[:, 0, 0, 0].copy()
        s.step(st, fp)
        np.testing.assert_array_equal(st.u_hat[:, 0, 0, 0], m + s.dt * fp[:, 0, 0, 0])
        if i == 0:
            # within one step a uniform force only moves the mean: all other modes are
            # bit-identical to an unforced step (later the changed mean advects the field)
            s.step(ref)
            other = np.ones(st.u_hat.shape[1:], bool)
            other[0, 0, 0] = False
            np.testing.assert_array_equal(st.u_hat[:, other], ref.u_hat[:, other])


def test_general_particle_force_momentum_exact_and_solenoidal():
    s = _solver()
    st = _random_state(s)
    rng = np.random.default_rng(9)
    for _ in range(4):
        fp = np.fft.rfftn(rng.standard_normal((3, N, N, N)), axes=(1, 2, 3)) / N ** 3
        m = st.u_hat[:, 0, 0, 0].copy()
        s.step(st, fp)
        np.testing.assert_array_equal(st.u_hat[:, 0, 0, 0], m + s.dt * fp[:, 0, 0, 0])
        assert _divergence(s, st.u_hat) < 1e-14


def test_restart_bit_for_bit_in_process():
    s = _solver(forcing_power=0.2, k_f=3.0)
    st = _random_state(s)
    for _ in range(5):
        s.step(st)
    a, b = st.copy(), st.copy()
    s2 = _solver(forcing_power=0.2, k_f=3.0, wisdom=s.export_wisdom())
    c = st.copy()
    for _ in range(5):
        s.step(a)
        s.step(b)
        s2.step(c)
    for x in (b, c):
        np.testing.assert_array_equal(x.u_hat, a.u_hat)
        np.testing.assert_array_equal(x.rhs_prev, a.rhs_prev)
        assert (x.t, x.step) == (a.t, a.step)


def test_restart_bit_for_bit_across_processes(tmp_path):
    s = _solver(forcing_power=0.2, k_f=3.0)
    st = _random_state(s)
    for _ in range(4):
        s.step(st)
    np.savez(tmp_path / "ckpt.npz", u_hat=st.u_hat, rhs_prev=st.rhs_prev, t=st.t, step=st.step,
             w0=np.frombuffer(s.export_wisdom()[0], np.uint8),
             w1=np.frombuffer(s.export_wisdom()[1], np.uint8),
             w2=np.frombuffer(s.export_wisdom()[2], np.uint8))
    ref = st.copy()
    for _ in range(6):
        s.step(ref)
    script = textwrap.dedent(f"""
        import numpy as np
        from turbagg.fluid.solver import FluidSolver, FluidState
        d = np.load({str(tmp_path / 'ckpt.npz')!r})
        w = tuple(d[k].tobytes() for k in ("w0", "w1", "w2"))
        s = FluidSolver({N}, 0.02, 0.01, forcing_power=0.2, k_f=3.0, threads=2, wisdom=w)
        st = FluidState(d["u_hat"].copy(), d["rhs_prev"].copy(), float(d["t"]), int(d["step"]))
        for _ in range(6):
            s.step(st)
        np.save({str(tmp_path / 'out.npy')!r}, st.u_hat)
    """)
    subprocess.run([sys.executable, "-c", script], check=True, env=dict(os.environ))
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), ref.u_hat)


def test_two_solvers_coexist():
    a = _solver(n=16, nu=0.02)
    b = _solver(n=24, nu=0.05, forcing_power=0.1, k_f=2.5)
    sa, sb = _random_state(a), _random_state(b)
    ref = sa.copy()
    for _ in range(3):
        a.step(sa)
        b.step(sb)
    a2 = _solver(n=16, nu=0.02)
    for _ in range(3):
        a2.step(ref)
    np.testing.assert_array_equal(sa.u_hat, ref.u_hat)


def test_float32_runs_and_tracks_float64():
    s64 = _solver(n=24, forcing_power=0.2, k_f=3.0)
    s32 = _solver(n=24, forcing_power=0.2, k_f=3.0, dtype="float32")
    a = _random_state(s64)
    b = FluidState(u_hat=a.u_hat.astype(np.complex64))
    for _ in range(20):
        s64.step(a)
        s32.step(b)
        s32.check_finite(b)
    assert b.u_hat.dtype == np.complex64 and b.rhs_prev.dtype == np.complex64
    assert _divergence(s32, b.u_hat) < 1e-6
    assert s32.energy(b) == pytest.approx(s64.energy(a), rel=1e-5)
    assert s32.velocity(b).dtype == np.float32
    assert s32.diagnostics(b)["epsilon"] == pytest.approx(s64.diagnostics(a)["epsilon"], rel=1e-4)


def test_check_finite_names_step_time_quantity():
    s = _solver()
    st = _random_state(s)
    s.step(st)
    s.check_finite(st)
    st.u_hat[1, 1, 0, 0] = np.nan
    with pytest.raises(FluidInstabilityError, match=r"step 1, t = 0.01: u_hat") as e:
        s.check_finite(st)
    assert (e.value.step, e.value.quantity) == (1, "u_hat has NaN/Inf")
    # a NaN in any retained mode reaches the checked block within one step
    st = _random_state(s)
    st.u_hat[0, 5, 3, 4] = np.inf
    s.step(st)
    with pytest.raises(FluidInstabilityError):
        s.check_finite(st)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="even"):
        FluidSolver(15, 0.01, 0.01)
    with pytest.raises(ValueError, match="dt"):
        FluidSolver(16, 0.01, 0.0)
    s = _solver()
    with pytest.raises(ValueError, match="u_hat"):
        s.step(FluidState(u_hat=np.zeros((3, 16, 16, 9), np.complex64)))
    st = _random_state(s)
    with pytest.raises(ValueError, match="f_p_hat"):
        s.step(st, np.zeros((3, 16, 16, 8), complex))


def test_first_step_is_euler_then_ab2():
    """Compare with the formulas of eq. 15 written out in NumPy for a 2-step run."""
    s = _solver(forcing_power=0.0)
    st = _random_state(s)
    g = s.grid
    e = np.exp(-s.nu * g.k2() * s.dt)
    m = g.dealias_mask()

    def pf(u_hat):  # P [u x omega] dealiased, from scratch with numpy FFTs
        kx, ky, kz = g.k_vectors()
        w_hat = np.stack([1j * (ky * u_hat[2] - kz * u_hat[1]),
                          1j * (kz * u_hat[0] - kx * u_hat[2]),
                          1j * (kx * u_hat[1] - ky * u_hat[0])])
        u = np.fft.irfftn(u_hat * m * N ** 3, s=(N,) * 3, axes=(1, 2, 3))
        w = np.fft.irfftn(w_hat * m * N ** 3, s=(N,) * 3, axes=(1, 2, 3))
        f = np.fft.rfftn(np.cross(u, w, axis=0), axes=(1, 2, 3)) / N ** 3 * m
        f[:, 0, 0, 0] = 0
        k2 = np.where(g.k2() == 0, 1, g.k2())
        sdot = (kx * f[0] + ky * f[1] + kz * f[2]) / k2
        return np.stack([f[0] - kx * sdot, f[1] - ky * sdot, f[2] - kz * sdot])

    u0 = st.u_hat.copy()
    f0 = pf(u0)
    u1 = e * u0 + s.dt * e * f0
    f1 = pf(u1)
    u2 = e * u1 + s.dt * (1.5 * e * f1 - 0.5 * e * e * f0)
    s.step(st)
    np.testing.assert_allclose(st.u_hat, u1, atol=1e-14 * np.abs(u1).max())
    s.step(st)
    np.testing.assert_allclose(st.u_hat, u2, atol=1e-14 * np.abs(u2).max())


@pytest.mark.parametrize("dealias", ["2/3", "none"])
def test_pruned_transforms_keep_their_zeros(dealias):
    """The pruned c2r never writes kz > k_max of its inputs (fft.py); the step relies on it."""
    s = _solver(forcing_power=0.2, k_f=3.0, dealias=dealias)
    st = _random_state(s)
    for _ in range(4):
        s.step(st)
        s.velocity(st)  # output transforms use their own buffers
        assert np.all(s._spec[..., s._nz_end:] == 0)


@pytest.mark.parametrize("dealias", ["2/3", "none"])
@pytest.mark.parametrize("fft", ["scipy", "numpy"])
def test_solver_backends_agree(fft, dealias):
    ref_solver = _solver(forcing_power=0.2, k_f=3.0, dealias=dealias)
    other = _solver(forcing_power=0.2, k_f=3.0, dealias=dealias, fft=fft)
    a = _random_state(ref_solver)
    b = a.copy()
    for _ in range(5):
        ref_solver.step(a)
        other.step(b)
    assert other.fft.name == fft
    np.testing.assert_allclose(b.u_hat, a.u_hat, rtol=0, atol=1e-13 * np.abs(a.u_hat).max())
