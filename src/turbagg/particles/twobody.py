"""Two-sphere head-on collisions with the full engine (validation of the contact laws).

Used by the tests and handy for calibrating a material: restitution of a Hertz-Tsuji contact,
capture of an adhesive (JKR) pair.
"""
import math

import numpy as np

from .state import ParticleState
from .system import DEMSystem


def head_on(material, models, v_rel, radius=0.02, density=10.0, dt=None, gap0=None,
            t_max=None, jkr_break="delta_c", substeps_per_contact=200, chunk=20):
    """Collide two equal spheres head on at relative speed ``v_rel`` (along x).

    Returns dict: restitution = outgoing / incoming relative normal speed (0 when captured),
    captured (still in contact at t_max), t_contact (time from first contact to separation),
    steps. dt defaults to the Hertz contact time at v_rel / ``substeps_per_contact`` (for a JKR
    pair also at most the JKR oscillation time / that number).
    """
    from .material import contact_scales

    m = 4.0 / 3.0 * math.pi * density * radius ** 3
    sc = contact_scales(material, radius, radius, m, m)
    if dt is None:
        dt = sc.t_contact(v_rel) / substeps_per_contact
    gap0 = 0.02 * radius if gap0 is None else gap0
    if t_max is None:
        t_max = gap0 / v_rel + 30.0 * sc.t_contact(v_rel)
    box = 20.0 * radius
    c = 0.5 * box
    x = np.array([[c - radius - 0.5 * gap0, c, c], [c + radius + 0.5 * gap0, c, c]])
    v = np.array([[0.5 * v_rel, 0, 0], [-0.5 * v_rel, 0, 0]], dtype=float)
    state = ParticleState(x, v, np.zeros((2, 3)), radius, density, box)
    system = DEMSystem(state, material, models=models, jkr_break=jkr_break)
    t_first = None
    t_sep = None
    steps = 0
    while system.time < t_max:
        system.step(dt, chunk)
        steps += chunk
        bonded = system.n_bonded() > 0
        if bonded and t_first is None:
            t_first = system.time
        if t_first is not None and not bonded:
            t_sep = system.time
            dv = state.v[1, 0] - state.v[0, 0]
            if dv > 0:  # moving apart and out of contact: done
                break
    dv = state.v[1, 0] - state.v[0, 0]
    captured = system.n_bonded() > 0
    return {"restitution": 0.0 if captured else dv / v_rel, "captured": captured,
            "t_contact": None if t_sep is None else t_sep - t_first, "steps": steps, "dt": dt,
            "system": system}
