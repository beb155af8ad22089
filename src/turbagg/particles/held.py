"""A DEM system's particles as the coupled stepper holds them from step to step.

The multiple-time-step loop (:mod:`turbagg.coupling.stepper`) takes ``n_p`` particle steps per
fluid step, and each reads the particles' state, looks ahead along their flight
(:func:`turbagg.particles.contacts.cover_flight`), selects the particles to sub-step from the
listed pairs and advances the split set (:mod:`turbagg.particles.handover`). A backend's
``hold(state, contacts, masses)`` (:class:`turbagg.backends.ParticleKernels`) gives the loop
one object for all of that, which keeps the state and the contact set in the backend's arrays
from step to step; :meth:`HeldSet.settle` writes them back into the
:class:`~turbagg.particles.state.ParticleState` and the
:class:`~turbagg.particles.contacts.ContactSet`, where outputs and checkpoints find them (the
stepper settles before every output, :meth:`turbagg.coupling.stepper.CoupledStepper.settle`).

:class:`HeldSet` is the CPU's: its arrays are the state's and the contact set's own, so nothing
is copied and settling does nothing. The CUDA backend's twin holds them on the device
(:class:`turbagg.backends.cuda_dem.DeviceSet`).
"""
from __future__ import annotations

import numpy as np

from . import contacts as _contacts

__all__ = ["HeldSet"]


class HeldSet:
    """The particles ``state`` and their ``contacts`` as the coupled stepper holds them, with
    the mass terms ``masses`` = (m, 1/m, 1/I) (:func:`turbagg.particles.integrator.mass_terms`),
    stepped by the backend's ``advance`` and ``advance_split`` (:mod:`turbagg.particles.integrator`,
    :mod:`turbagg.particles.handover`).

    Attributes x, v, omega (N, 3), radius and mass (N,) are the arrays the loop computes with;
    here the state's own."""

    def __init__(self, advance, advance_split, state, contacts, masses):
        self._advance, self._advance_split = advance, advance_split
        self.state, self.contacts, self.masses = state, contacts, masses

    @property
    def x(self):
        return self.state.x

    @property
    def v(self):
        return self.state.v

    @property
    def omega(self):
        return self.state.omega

    @property
    def radius(self):
        return self.state.radius

    @property
    def mass(self):
        return self.masses[0]

    def cover_flight(self, accel, dt_p: float, safety: float, margin: float) -> tuple[bool, bool]:
        """:func:`turbagg.particles.contacts.cover_flight` of the held particles flying with
        their velocities and the accelerations ``accel``: (rebuilt, widened)."""
        return _contacts.cover_flight(self.contacts, self.state, self.state.v, accel, dt_p, safety, margin)

    def listed_pairs(self):
        """(pi, pj, bonded) of the current list (:func:`turbagg.particles.contacts.listed_pairs`)."""
        return _contacts.listed_pairs(self.contacts)

    def advance_all(self, n_c: int, dt_c: float, f_ext, m_ext, reuse_forces: bool = False) -> None:
        """Every particle by ``n_c`` collision sub-steps of ``dt_c`` under the fixed loads."""
        self._advance(self.state, None, n_c, dt_c, f_ext, m_ext, self.contacts, self.masses,
                      reuse_forces=reuse_forces)

    def advance_split(self, sub, n_c: int, dt_p: float, f_ext, m_ext, reuse_forces: bool = False,
                      handover: str = "join") -> dict:
        """The split particle step of :func:`turbagg.particles.handover.advance_split` for the
        uint8 mask ``sub`` (N,) of the particles to sub-step (grown in place by those that
        join). Returns its counts and ``substepped``, the particles sub-stepped at the end."""
        mask = sub.view(np.bool_)
        out = self._advance_split(self.state, mask, n_c, dt_p, f_ext, m_ext, self.contacts, self.masses,
                                  reuse_forces=reuse_forces, handover=handover)
        out["substepped"] = int(np.count_nonzero(mask))
        return out

    def settle(self) -> None:
        """Write the held arrays back into the state and the contact set (here they are
        theirs: nothing to do)."""
