"""Bad input fails loudly; material constructors, derived numbers, lattice and file readers."""
import math

import h5py
import numpy as np
import pytest

from turbagg.particles.contact.compose import build_contact_law, validate_setup
from turbagg.particles.initial import lattice, read_particles, write_particles_csv
from turbagg.particles.material import Material, check_collision_step, contact_scales
from turbagg.particles.state import ParticleState, validate_state


def _state(**kw):
    x = np.array([[0.1, 0.1, 0.1], [0.5, 0.5, 0.5], [0.9, 0.2, 0.3]])
    args = dict(x=x, v=np.zeros((3, 3)), omega=np.zeros((3, 3)), radius=0.02, density=10.0,
                box=1.0)
    args.update(kw)
    return ParticleState(**args)


@pytest.mark.parametrize("field, value, match", [
    ("radius", np.array([0.02, -0.01, 0.02]), "particle 1: radius must be positive"),
    ("density", np.array([10.0, 10.0, 0.0]), "particle 2: density must be positive"),
    ("v", np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0]]), "particle 1: v is not finite"),
    ("x", np.array([[0.1, 0.1, 0.1], [0.5, 1.2, 0.5], [0.9, 0.2, 0.3]]),
     "particle 1: position .* outside the box"),
    ("x", np.array([[0.1, 0.1, 0.1], [0.5, 0.5, 0.5], [0.5, 0.5, 0.52]]),
     "particles 1 and 2 overlap"),
    ("omega", np.array([[0, 0, 0], [0, 0, 0], [np.inf, 0, 0]]),
     "particle 2: omega is not finite"),
])
def test_validate_state_names_the_offender(field, value, match):
    with pytest.raises(ValueError, match=match):
        validate_state(_state(**{field: value}))


def test_overlap_across_boundary_detected():
    x = np.array([[0.001, 0.5, 0.5], [0.975, 0.5, 0.5]])
    st = ParticleState(x, np.zeros((2, 3)), np.zeros((2, 3)), 0.02, 1.0, 1.0)
    with pytest.raises(ValueError, match="overlap"):
        validate_state(st)


def test_material_constructors_agree():
    u, rho, r = 0.27, 10.0, 0.02
    m = Material.from_dimensionless(el=1.2e6, ad=12.3, velocity_scale=u, density=rho, radius=r)
    assert m.e_eff == pytest.approx(1.2e6 * rho * u ** 2)
    assert 2 * m.surface_energy / (rho * u ** 2 * 2 * r) == pytest.approx(12.3)
    p = Material.from_physical(m.young_modulus, 0.3, m.surface_energy)
    assert p == m
    with pytest.raises(ValueError, match="restitution"):
        Material(young_modulus=1e6, restitution=1.5)
    with pytest.raises(ValueError, match="young_modulus"):
        Material(young_modulus=-1.0)


def test_derived_numbers():
    mat = Material(young_modulus=2 * 0.91e6, surface_energy=0.2)
    mass = 4 / 3 * math.pi * 10 * 0.02 ** 3
    sc = contact_scales(mat, 0.02, 0.02, mass, mass)
    assert sc.f_c == pytest.approx(3 * math.pi * 0.2 * 0.01)
    assert sc.delta_c == pytest.approx(sc.a0 ** 2 / (2 * 6 ** (1 / 3) * 0.01))
    assert sc.v_capture == pytest.approx(math.sqrt(2 * 0.9355 * sc.f_c * sc.delta_c
                                                   / (mass / 2)))
    n = check_collision_step(1.25e-5, sc, v_impact=0.27)
    assert 80 < n < 110  # physics.md 2.2: about 100 sub-steps at E = 1e6
    with pytest.raises(ValueError, match="does not resolve the contact"):
        check_collision_step(1e-4, sc, v_impact=0.27)


def test_compose_fails_loudly():
    mat = Material(young_modulus=1e6, surface_energy=0.2)
    with pytest.raises(ValueError, match="unknown sliding model 'coulomb'"):
        build_contact_law(mat, sliding="coulomb")
    with pytest.raises(ValueError, match="needs surface_energy"):
        build_contact_law(Material(young_modulus=1e6))
    with pytest.raises(ValueError, match="rolling resistance"):
        build_contact_law(Material(young_modulus=1e6), normal="hertz")
    with pytest.raises(ValueError, match="jkr_break"):
        build_contact_law(mat, jkr_break="never")
    law = build_contact_law(mat)
    r = np.full(4, 0.02)
    gap = law.separation_gap(r)
    with pytest.raises(ValueError, match="below the JKR separation"):
        validate_setup(law, r, 10.0, 0.5 * gap)
    with pytest.raises(ValueError, match="history array"):
        validate_setup(law, r, 10.0, gap, hist=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="does not resolve"):
        validate_setup(law, r, 10.0, gap, dt_c=1e-3, v_impact=0.3)


def test_lattice():
    st = lattice(4, 2 * math.pi, 0.02, density=10.0, velocity_std=0.1, seed=1)
    assert st.n == 64
    np.testing.assert_allclose(st.v.mean(axis=0), 0, atol=1e-15)
    with pytest.raises(ValueError, match="spacing"):
        lattice(200, 1.0, 0.01)


def test_read_csv_and_hdf5(tmp_path):
    st = lattice(3, 1.0, 0.02, velocity_std=0.1, seed=2)
    st.omega[:] = 1.5
    p = tmp_path / "p.csv"
    write_particles_csv(p, st)
    got = read_particles(p, box=1.0, density=1.0)
    np.testing.assert_allclose(got.x, st.x)
    np.testing.assert_allclose(got.omega, st.omega)
    h = tmp_path / "p.h5"
    with h5py.File(h, "w") as f:
        for k, name in enumerate("x y z".split()):
            f[name] = st.x[:, k] + 1.0  # outside the box: wrapped, image counted
            f["v" + name] = st.v[:, k]
    with pytest.raises(ValueError, match="outside the box"):
        read_particles(h, box=1.0, radius=0.02)
    got = read_particles(h, box=1.0, radius=0.02, wrap=True)
    np.testing.assert_allclose(got.x, st.x, atol=1e-15)
    np.testing.assert_array_equal(got.image, 1)
    np.testing.assert_allclose(got.omega, 0.0)


@pytest.mark.parametrize("text, match", [
    ("x,y,z,vx,vy\n0.1,0.1,0.1,0,0\n", r"missing column\(s\) \['vz'\]"),
    ("x,y,z,vx,vy,vz\n0.1,nan,0.1,0,0,0\n", "column y row 0 is not finite"),
    ("x,y,z,vx,vy,vz,wx\n0.1,0.1,0.1,0,0,0,1\n", "wx, wy, wz"),
])
def test_reader_errors(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_particles(p, box=1.0, radius=0.02)


def test_reader_needs_radius(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("x,y,z,vx,vy,vz\n0.1,0.1,0.1,0,0,0\n")
    with pytest.raises(ValueError, match="no radius"):
        read_particles(p, box=1.0)


def _section(text, name, following):
    body = text.split(name, 1)[1]
    if following is not None:
        body = body.split(following, 1)[0]
    return np.loadtxt(body.strip().splitlines(), ndmin=2)


def test_lammps_data_file_is_the_state(tmp_path):
    """The data file holds the very turbagg state, row by row and bit for bit (%.17g round
    trips a float64): ids 1..N, one type, diameter 2 r, density, x; then v and Omega. Radii,
    densities and spins differ per particle so a shifted or swapped column shows."""
    from turbagg.bench import dem

    rng = np.random.default_rng(4)
    st = lattice(3, 1.0, 0.02, 10.0, 0.3, seed=1)
    st = ParticleState(st.x, st.v, rng.normal(0.0, 5.0, (st.n, 3)),
                       rng.uniform(0.01, 0.02, st.n), rng.uniform(5.0, 15.0, st.n), st.box)
    path = tmp_path / "s.data"
    dem.write_lammps_data(path, st)
    text = path.read_text()
    head = text.split("Atoms # sphere")[0]
    assert f"\n{st.n} atoms\n1 atom types\n" in head
    for axis in "xyz":
        bounds = next(ln for ln in head.splitlines() if ln.endswith(f"{axis}lo {axis}hi"))
        assert tuple(map(float, bounds.split()[:2])) == (0.0, st.box)
    atoms = _section(text, "Atoms # sphere", "Velocities")
    vel = _section(text, "Velocities", None)
    assert atoms.shape == (st.n, 7) and vel.shape == (st.n, 7)
    np.testing.assert_array_equal(atoms[:, 0], np.arange(1, st.n + 1))
    np.testing.assert_array_equal(vel[:, 0], np.arange(1, st.n + 1))
    np.testing.assert_array_equal(atoms[:, 1], 1)
    np.testing.assert_array_equal(atoms[:, 2], 2 * st.radius)
    np.testing.assert_array_equal(atoms[:, 3], st.density)
    np.testing.assert_array_equal(atoms[:, 4:7], st.x)
    np.testing.assert_array_equal(vel[:, 1:4], st.v)
    np.testing.assert_array_equal(vel[:, 4:7], st.omega)


def test_lammps_input_maps_the_contact_law():
    """The LAMMPS granular coefficients follow from the material as bench/dem.py states it,
    recomputed here from physics.md 2.2: E_p and sigma as given (LAMMPS forms 1/E =
    2(1 - sigma^2)/E_p itself); gamma per surface (F_c = 3 pi gamma R in both codes);
    viscoelastic eta_n = eta_n0 a m_eff equal to the Tsuji eta_N = alpha(e) (2 m_eff k_N)^(1/2),
    k_N = (4/3) E a, at a = a0 = (9 pi gamma R^2/E)^(1/3); mindlin with mu_f; rolling sds with
    k_roll = 4 F_c / R (k_R at a = a0) and mu_roll = 2 theta_crit (torque limit mu_roll 2 F_c R
    = 4 F_c theta_crit R). A non-default material, radius and density make each term count.
    Numbers are written with %.17g, so they match the recomputation to round-off (1e-13)."""
    from turbagg.bench import dem

    mat = Material(young_modulus=3.0e5, poisson=0.25, surface_energy=0.35, friction=0.4,
                   restitution=0.3, rolling_angle_crit=0.02)
    r, rho, dt, skin = 0.03, 7.0, 2.5e-6, 0.004
    inp = dem.lammps_input("s.data", mat, r, rho, dt, skin, 5, 10)
    lines = inp.splitlines()
    first = {ln.split()[0]: ln.split()[1:] for ln in lines if ln.strip()}
    assert first["read_data"] == ["s.data"]
    assert first["pair_style"] == ["granular"]
    assert float(first["timestep"][0]) == dt
    assert first["neighbor"][1] == "bin" and float(first["neighbor"][0]) == skin
    assert "nve/sphere" in first["fix"]
    runs = [ln.split()[1] for ln in lines if ln.startswith("run ")]
    assert runs == ["5", "10"]  # warm-up first; the last "Loop time" is the timed run

    tok = first["pair_coeff"]
    assert tok[:3] == ["*", "*", "jkr"]
    words = [t for t in tok[3:] if not _is_number(t)]
    assert words == ["damping", "viscoelastic", "tangential", "mindlin", "NULL", "rolling",
                     "sds", "twisting", "marshall"]
    e_p, eta_n0, sigma, gamma = map(float, tok[3:7])
    mu = float(tok[tok.index("mindlin") + 3])
    assert tok[tok.index("mindlin") + 2] == "1.0"  # x_gamma_t: tangential dashpot = normal
    k_roll, gamma_roll, mu_roll = map(float, tok[tok.index("sds") + 1:tok.index("sds") + 4])

    r_eff = r / 2
    m_eff = 4 / 3 * math.pi * rho * r ** 3 / 2
    e_eff = 3.0e5 / (2 * (1 - 0.25 ** 2))
    f_c = 3 * math.pi * 0.35 * r_eff
    a0 = (9 * math.pi * 0.35 * r_eff ** 2 / e_eff) ** (1 / 3)
    e = 0.3
    alpha = (1.2728 - 4.2783 * e + 11.087 * e ** 2 - 22.348 * e ** 3 + 27.467 * e ** 4
             - 18.022 * e ** 5 + 4.8218 * e ** 6)
    eta_tsuji = alpha * math.sqrt(2 * m_eff * 4 / 3 * e_eff * a0)
    assert (e_p, sigma, gamma, mu) == (3.0e5, 0.25, 0.35, 0.4)
    assert eta_n0 * a0 * m_eff == pytest.approx(eta_tsuji, rel=1e-13)
    assert k_roll == pytest.approx(4 * f_c / r_eff, rel=1e-13)
    assert (gamma_roll, mu_roll) == (0.0, 2 * 0.02)


def _is_number(t):
    try:
        float(t)
    except ValueError:
        return False
    return True


def test_lammps_availability_is_reported_not_hidden():
    """Without LAMMPS the reason names what is missing and reaches the benchmark's JSON
    unchanged (no silent fallback); with LAMMPS the launcher paths exist."""
    import shutil

    from turbagg.bench import dem

    ok, info = dem.lammps_available()
    out = dem.bench_dem(threads=(1,), systems=(), scaling=False, lammps=True)
    if ok:
        assert shutil.which(info["lmp"]) and shutil.which(info["mpiexec"])
        assert out["lammps"]["ran"] is True and out["lammps"]["lmp"] == info["lmp"]
    else:
        try:
            import lammps  # noqa: F401
            assert "not both on PATH" in info
        except Exception:  # ImportError, or a broken shared library
            assert info.startswith("lammps module does not import") and "pip install" in info
        assert out["lammps"] == {"skipped": info}
    off = dem.bench_dem(threads=(1,), systems=(), scaling=False, lammps=False)
    assert off["lammps"] == {"skipped": "lammps=False (--no-lammps)"}
    assert off["systems"] == {}
