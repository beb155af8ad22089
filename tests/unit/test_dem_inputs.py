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


def test_lammps_driver_inputs(tmp_path):
    """The optional LAMMPS comparison writes the very turbagg state and the closest law, and
    says why it is skipped when LAMMPS is missing (no silent fallback)."""
    from turbagg.bench import dem

    st = lattice(3, 1.0, 0.02, 10.0, 0.3, seed=1)
    path = tmp_path / "s.data"
    dem.write_lammps_data(path, st)
    text = path.read_text()
    atoms = np.loadtxt(text.split("Atoms # sphere")[1].split("Velocities")[0].strip().splitlines())
    vel = np.loadtxt(text.split("Velocities")[1].strip().splitlines())
    np.testing.assert_array_equal(atoms[:, 4:7], st.x)
    np.testing.assert_array_equal(atoms[:, 2], 2 * st.radius)
    np.testing.assert_array_equal(vel[:, 1:4], st.v)
    inp = dem.lammps_input("s.data", dem.MATERIAL, 0.02, 10.0, dem.DT, 0.002, 5, 10)
    assert "pair_coeff * * jkr" in inp and "twisting marshall" in inp
    assert "fix 1 all nve/sphere" in inp and "timestep 1.25" in inp
    ok, info = dem.lammps_available()
    assert isinstance(ok, bool) and (ok or isinstance(info, str))
