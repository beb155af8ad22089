"""Pure-DEM runs: a small facade holding state, compiled law, neighbour list and history."""
import numpy as np

from .contact.compose import H_BONDED, build_contact_law, validate_setup
from .contacts import get_history as _get_history, make_contact_set, set_history as _set_history
from .state import OVERLAP_TOL, validate_state


def checked_law(state, material, models=None, jkr_break="delta_c", lever_arm="contact_point", dt=None,
                v_impact=None, min_substeps=20, overlap_tol=OVERLAP_TOL):
    """The compiled contact law of :class:`DEMSystem` (its parameters) after its checks of
    ``state``: the state itself (``validate_state``, with the initial-overlap check unless
    ``overlap_tol`` is None), and, given ``dt``, that dt resolves the stiffest contact at impact
    speed ``v_impact``. ``state`` None: the law alone, unchecked (a process that does not hold
    the particles, whose set was checked where it is held). A failed check is a ValueError."""
    if state is not None:
        validate_state(state, overlap_tol=overlap_tol or 0.0, check_overlaps=overlap_tol is not None)
    law = build_contact_law(material, jkr_break=jkr_break, lever_arm=lever_arm, **(models or {}))
    if state is not None and dt is not None:
        validate_setup(law, state.radius, state.density, law.separation_gap(state.radius), dt_c=dt,
                       v_impact=v_impact, min_substeps=min_substeps)
    return law


class DEMSystem:
    """A particle set with one contact law.

    Parameters
    ----------
    state      ParticleState (validated; taken by reference and advanced in place)
    material   Material
    models     dict of model names per axis (keys normal, damping, sliding, rolling, twisting;
               missing keys take the defaults of build_contact_law)
    jkr_break  'delta_c' | 'max_tension';  lever_arm 'contact_point' | 'radius'
    skin       neighbour skin (default contacts.default_skin: 0.1 r_max, up to r_max in dilute
               sets);  rebuild_every: also rebuild on this schedule
    dt, v_impact   if given, check that dt resolves the stiffest contact at impact speed v_impact
    overlap_tol    initial-overlap check (fraction of the smaller radius); None skips it, e.g.
                   when restarting from a checkpoint taken mid-collision
    backend    the :class:`turbagg.backends.Backend` whose particle kernels advance it
               (default: CPU)
    """

    def __init__(self, state, material, models=None, jkr_break="delta_c",
                 lever_arm="contact_point", skin=None, rebuild_every=0, dt=None, v_impact=None,
                 min_substeps=20, overlap_tol=OVERLAP_TOL, backend=None):
        from turbagg.backends import get_backend

        self.backend = backend or get_backend("cpu")
        self.law = checked_law(state, material, models, jkr_break, lever_arm, dt, v_impact, min_substeps,
                               overlap_tol)
        self.state = state
        self.contacts = make_contact_set(self.law, state, skin=skin, rebuild_every=rebuild_every)
        self.time = 0.0
        self.n_steps = 0

    # -- the set as a whole (what the coupled stepper asks of any particle system) ---------
    @property
    def box(self) -> float:
        """Side L of the periodic box."""
        return self.state.box

    @property
    def n_particles(self) -> int:
        """Number of particles."""
        return self.state.n

    @property
    def r_max(self) -> float:
        """Largest radius (0 for an empty set)."""
        return float(self.state.radius.max(initial=0.0))

    # -- stepping ---------------------------------------------------------------------------
    def step(self, dt, n=1, f_ext=None, m_ext=None, subset=None):
        """Advance ``n`` velocity-Verlet steps of ``dt`` (see integrator.advance)."""
        self.backend.particles.advance(self.state, subset, n, dt, f_ext, m_ext, self.contacts)
        self.time += n * dt
        self.n_steps += n

    # -- observables ------------------------------------------------------------------------
    def kinetic_energy(self):
        """(translational, rotational) kinetic energy: sum m v^2/2, sum I Omega^2/2."""
        s = self.state
        et = 0.5 * float(np.sum(s.mass * np.sum(s.v * s.v, axis=1)))
        er = 0.5 * float(np.sum(s.inertia * np.sum(s.omega * s.omega, axis=1)))
        return et, er

    def _bonded(self):
        return self.contacts.hist[:, H_BONDED] != 0.0

    def n_bonded(self):
        """Pairs in mechanical contact (JKR: bonded, including necking at negative overlap)."""
        return int(np.count_nonzero(self._bonded()))

    def first_nonfinite(self):
        """(name, i) of the first of x, v, Omega with a non-finite value and its first such
        particle; None when all are finite."""
        for name in ("x", "v", "omega"):
            bad = ~np.isfinite(getattr(self.state, name)).all(axis=1)
            if bad.any():
                return name, int(np.argmax(bad))
        return None

    def n_contacts(self):
        """Pairs with positive overlap delta > 0 (geometric contacts)."""
        s = self.state
        nl = self.contacts.nlist
        d = s.x[nl.pj] - s.x[nl.pi]
        d -= s.box * np.floor(d / s.box + 0.5)
        dist = np.sqrt(np.sum(d * d, axis=1))
        return int(np.count_nonzero(s.radius[nl.pi] + s.radius[nl.pj] - dist > 0))

    def bonded_pairs(self):
        """(M, 2) int64 array of bonded pairs i < j, sorted."""
        b = self._bonded()
        nl = self.contacts.nlist
        return np.stack([nl.pi[b], nl.pj[b]], axis=1)

    def linear_momentum(self):
        """Total sum m v, shape (3,)."""
        s = self.state
        return (s.mass[:, None] * s.v).sum(axis=0)

    def angular_momentum(self, origin=(0.0, 0.0, 0.0)):
        """sum (x_u - origin) x m v + I Omega with unwrapped positions x_u = x + image L.

        Contact forces conserve it exactly (to round-off, lever_arm 'contact_point') as long as
        every contact is between particles whose unwrapped positions are minimum images of each
        other: a contact across the periodic boundary in unwrapped coordinates adds the torque
        L k x F of the image shift k (a periodic box has no conserved angular momentum)."""
        s = self.state
        r = s.unwrapped() - np.asarray(origin, float)
        return (np.cross(r, s.mass[:, None] * s.v).sum(axis=0)
                + (s.inertia[:, None] * s.omega).sum(axis=0))

    # -- checkpoints -----------------------------------------------------------------------
    def get_history(self):
        """Pair history {'keys', 'hist'} (copies), for bit-for-bit checkpoints with the state."""
        return _get_history(self.contacts)

    def set_history(self, data):
        """Restore a history from :meth:`get_history` (the state must be restored first)."""
        _set_history(self.contacts, self.state, data)
