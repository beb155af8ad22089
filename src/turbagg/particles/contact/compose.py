"""Compose the chosen contact sub-models into one compiled pair law (design rule 3).

:func:`build_contact_law` takes one name per axis (the config keywords ``normal``, ``damping``,
``sliding``, ``rolling``, ``twisting``), validates the combination and builds, once, a numba pair
function and the parallel loops over a pair list that call it. numba freezes the closure's
functions at compile time, so there is no dispatch in the hot loop; compiled code is cached on
disk per combination (the cache key includes the closure contents).

Sign conventions (paper eq. 9): n = (x_j - x_i)/|x_j - x_i| (minimum image), overlap
delta = r_i + r_j - |x_j - x_i|, the elastic force F_ne > 0 repels: force on i is
-(F_ne + eta_N v_n) n + F_s, force on j the opposite.

Torques. The sliding force acts at the contact point at lever arms l_i, l_j from the centres:
torque on i is l_i n x F_s, on j l_j n x F_s; the rolling and twisting torques on j are minus those
on i. ``lever_arm="contact_point"`` (default, [choice]) uses l_i = d r_i/(r_i + r_j) with
l_i + l_j = d, so for every pair x_i x F_i + x_j x F_j + T_i + T_j = 0 exactly (angular momentum
conserved to round-off). ``lever_arm="radius"`` uses l = r_i, r_j as printed in physics.md 2.2
(Marshall 2009); it differs by O(delta/r) ~ 1e-3 and leaves a per-pair angular-momentum defect of
delta n x F_s. The same lever arms enter the slip velocity, so the sliding force does no work on a
rigid motion.

History row per pair (HIST_FIELDS, generated from the axes' declared slots): xi_s (3), xi_R (3),
xi_t, contact radius a, bonded flag; the ``H_*`` constants name the slots. The parameter record
(PARAM_FIELDS, named by the ``P_*`` constants) is a float64 array, so one compiled law serves any
material. Which model combinations are allowed follows from what each model declares
(:class:`.model.Model`; :func:`combination_problems`), and the config's choices are these tables.
"""
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..material import Material, check_collision_step, contact_scales, largest_separation_distance
from ..neighbors import separation
from ._vec import FASTMATH, cross, dot, norm, scale
from . import damping, normal, rolling, sliding, twisting
from .damping import DAMPING, tsuji_alpha
from .normal import BREAK_RATIOS, NORMAL, jkr_scales
from .rolling import ROLLING
from .sliding import SLIDING
from .twisting import TWISTING

#: Axis (config key in ``[contact]``) → its table, in the order the pair law applies them.
FAMILIES = {"normal": NORMAL, "damping": DAMPING, "sliding": SLIDING, "rolling": ROLLING,
            "twisting": TWISTING}
#: The history row: the slots of the tangential axes, then those of the normal axis.
HIST_FIELDS = sliding.HISTORY + rolling.HISTORY + twisting.HISTORY + damping.HISTORY + normal.HISTORY
HIST_SIZE = len(HIST_FIELDS)
H_XI_S = HIST_FIELDS.index("xi_s_x")  # xi_s: slots H_XI_S .. H_XI_S + 2 (x, y, z)
H_XI_S_Y = HIST_FIELDS.index("xi_s_y")
H_XI_S_Z = HIST_FIELDS.index("xi_s_z")
H_XI_R = HIST_FIELDS.index("xi_r_x")  # xi_R: slots H_XI_R .. H_XI_R + 2 (x, y, z)
H_XI_R_Y = HIST_FIELDS.index("xi_r_y")
H_XI_R_Z = HIST_FIELDS.index("xi_r_z")
H_XI_T = HIST_FIELDS.index("xi_t")
H_A = HIST_FIELDS.index("a")
H_BONDED = HIST_FIELDS.index("bonded")
#: The parameter record of a law (float64, read-only).
PARAM_FIELDS = ("e_eff", "g_eff", "surface_energy", "friction", "alpha", "rolling_angle_crit",
                "break_ratio")
P_E_EFF = PARAM_FIELDS.index("e_eff")
P_G_EFF = PARAM_FIELDS.index("g_eff")
P_SURFACE_ENERGY = PARAM_FIELDS.index("surface_energy")
P_FRICTION = PARAM_FIELDS.index("friction")
P_ALPHA = PARAM_FIELDS.index("alpha")
P_ROLLING_ANGLE_CRIT = PARAM_FIELDS.index("rolling_angle_crit")
P_BREAK_RATIO = PARAM_FIELDS.index("break_ratio")
#: Lever arm of the tangential force (module docstring), the ``contact.lever_arm`` choices.
LEVER_ARMS = ("contact_point", "radius")


def combination_problems(names: dict[str, str], surface_energy: float | None = None,
                         energy_name: str = "surface_energy") -> list[str]:
    """What is wrong with a choice of one model per axis, given the surface energy γ (None:
    not known yet), as messages naming the config keys; empty when the combination is valid.

    Generated from the models' declarations (:class:`.model.Model`): an adhesive normal model
    needs γ > 0 and a non-adhesive one with a force refuses γ > 0; a model that needs adhesion
    or a normal force needs a normal model that has it. ``energy_name`` is how the caller names
    γ (``surface_energy``, or ``ad`` in the dimensionless form).
    """
    out = []
    for axis, name in names.items():
        if name not in FAMILIES[axis]:
            out.append(f"unknown {axis} model {name!r}; choose one of {sorted(FAMILIES[axis])}")
    if out:
        return out
    n = names["normal"]
    nm = NORMAL[n]
    adhesive = sorted(k for k, m in NORMAL.items() if m.adhesive)
    plain = sorted(k for k, m in NORMAL.items() if m.force and not m.adhesive)
    if surface_energy is not None:
        if nm.adhesive and not surface_energy > 0:
            out.append(f"normal = {n!r} needs {energy_name} > 0; without adhesion set normal = "
                       f"{' or '.join(map(repr, plain))} and every model that needs adhesion to 'none'")
        if nm.force and not nm.adhesive and surface_energy > 0:
            out.append(f"normal = {n!r} has no adhesion but {energy_name} = {surface_energy:g} > 0; use normal = "
                       f"{' or '.join(map(repr, adhesive))}")
    for axis, name in names.items():
        m = FAMILIES[axis][name]
        why = f" ({m.reason})" if m.reason else ""
        if m.needs_adhesion and not nm.adhesive:
            out.append(f"{axis} = {name!r}{why} needs adhesion (normal = {' or '.join(map(repr, adhesive))}); "
                       f"set {axis} = 'none'")
        elif m.needs_force and not nm.force:
            out.append(f"{axis} = {name!r} needs a normal force; normal = {n!r} allows only 'none' here")
    return out


def make_pair_function(normal_fn, damping_fn, sliding_fn, rolling_fn, twisting_fn, contact_point):
    """Build the compiled pair law from five point functions (fixed order: normal, damping,
    sliding, rolling, twisting). Returns (pair, pair_scaled): ``pair_scaled`` takes the pair's
    radius-only constants (r_eff, F_c, a0, delta_c; see :func:`pair_scales`) as arguments, so a
    loop can compute them once per neighbour-list build instead of once per pair and sub-step
    (a cube root and three divisions); ``pair`` computes them and calls it."""

    @numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
    def pair_scaled(dx, vi, vj, wi, wj, sizes, jkr, params, h, dt):
        """As ``pair`` with sizes = (r_i, r_j, m_i, m_j) and jkr = (r_eff, F_c, a0, delta_c):
        r_eff = r_i r_j/(r_i + r_j) and the JKR scales of :func:`.normal.jkr_scales`."""
        ri, rj, mi, mj = sizes
        r_eff, f_c, a0, delta_c = jkr
        e_eff = params[P_E_EFF]
        g_eff = params[P_G_EFF]
        d = norm(dx)
        delta = ri + rj - d
        f_ne, a, bonded = normal_fn(delta, r_eff, e_eff, f_c, a0, delta_c, h[H_A], h[H_BONDED],
                                    params[P_BREAK_RATIO])
        z = (0.0, 0.0, 0.0)
        if bonded < 0.5:
            return z, z, z, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        n = scale(1.0 / d, dx)
        m_eff = mi * mj / (mi + mj)
        if contact_point:
            li = d * ri / (ri + rj)
            lj = d * rj / (ri + rj)
        else:
            li = ri
            lj = rj
        lw = (li * wi[0] + lj * wj[0], li * wi[1] + lj * wj[1], li * wi[2] + lj * wj[2])
        c = cross(lw, n)
        vrel = (vi[0] - vj[0] + c[0], vi[1] - vj[1] + c[1], vi[2] - vj[2] + c[2])
        vn = dot(vrel, n)
        vs = (vrel[0] - vn * n[0], vrel[1] - vn * n[1], vrel[2] - vn * n[2])
        eta_n = damping_fn(a, e_eff, m_eff, params[P_ALPHA])
        fn = f_ne + eta_n * vn
        f_crit = params[P_FRICTION] * abs(f_ne + 2.0 * f_c)
        k_t = 8.0 * g_eff * a
        fs, xs = sliding_fn((h[H_XI_S], h[H_XI_S_Y], h[H_XI_S_Z]), vs, n, k_t, eta_n, f_crit, dt)
        f = (fs[0] - fn * n[0], fs[1] - fn * n[1], fs[2] - fn * n[2])
        nf = cross(n, fs)
        dw = (wi[0] - wj[0], wi[1] - wj[1], wi[2] - wj[2])
        vl = scale(-r_eff, cross(dw, n))
        xa = a / a0 if a0 > 0.0 else 0.0
        k_r = 4.0 * f_c * xa * math.sqrt(xa)
        mr, xr = rolling_fn((h[H_XI_R], h[H_XI_R_Y], h[H_XI_R_Z]), vl, n, k_r,
                            params[P_ROLLING_ANGLE_CRIT] * r_eff, dt)
        mt, xt = twisting_fn(h[H_XI_T], dot(dw, n), 0.5 * k_t * a * a, 0.5 * eta_n * a * a, a,
                             f_crit, dt)
        ti = (li * nf[0] + mr[0] + mt * n[0], li * nf[1] + mr[1] + mt * n[1],
              li * nf[2] + mr[2] + mt * n[2])
        tj = (lj * nf[0] - mr[0] - mt * n[0], lj * nf[1] - mr[1] - mt * n[1],
              lj * nf[2] - mr[2] - mt * n[2])
        return f, ti, tj, (xs[0], xs[1], xs[2], xr[0], xr[1], xr[2], xt, a, bonded)  # HIST_FIELDS order

    @numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
    def pair(dx, vi, vj, wi, wj, ri, rj, mi, mj, params, h, dt):
        """One pair: dx = x_j - x_i (minimum image, 3-tuple), velocities, spins, radii, masses,
        parameter record, incoming history 9-tuple, step dt. Returns (force on i, torque on i,
        torque on j, new history 9-tuple)."""
        r_eff = ri * rj / (ri + rj)
        f_c, a0, delta_c = jkr_scales(r_eff, params[P_E_EFF], params[P_SURFACE_ENERGY])
        return pair_scaled(dx, vi, vj, wi, wj, (ri, rj, mi, mj), (r_eff, f_c, a0, delta_c), params, h, dt)

    return pair, pair_scaled


@numba.njit(cache=True, parallel=True, error_model="numpy", fastmath=FASTMATH)
def pair_scales(radius, pi, pj, params, out):
    """Radius-only constants of each listed pair, out (P, 4) = (r_eff, F_c, a0, delta_c), with
    the same expressions as ``pair`` (so cached and on-the-fly values are bit-identical).
    Computed at every neighbour-list build (radii are fixed during a run)."""
    for k in numba.prange(pi.shape[0]):
        ri = radius[pi[k]]
        rj = radius[pj[k]]
        r_eff = ri * rj / (ri + rj)
        f_c, a0, delta_c = jkr_scales(r_eff, params[P_E_EFF], params[P_SURFACE_ENERGY])
        out[k, 0] = r_eff
        out[k, 1] = f_c
        out[k, 2] = a0
        out[k, 3] = delta_c


def make_pair_one(pair_scaled, cached):
    """The work of one listed pair k = (i, j) of a pair loop (:func:`make_pair_loop`), the body
    of the CPU's parallel loop and of the CUDA pair kernel
    (:mod:`turbagg.backends.cuda_particles`):
    ``pair_one(k, i, j, active, x, v, omega, radius, mass, params, scales, hist, f_out, ti_out,
    tj_out, box, dt, obstacles)`` on the fields of the records of
    :mod:`turbagg.particles.records`.  Its results go to row k of the outputs and the history
    only; the skip rules are :func:`make_pair_loop`'s."""

    @numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
    def pair_one(k, i, j, active, x, v, omega, radius, mass, params, scales, hist, f_out, ti_out, tj_out, box, dt,
                 obstacles):
        for c in range(3):
            f_out[k, c] = 0.0
            ti_out[k, c] = 0.0
            tj_out[k, c] = 0.0
        skipped = (active[i] == 0 or active[j] == 0) and (not obstacles or (active[i] == 0 and active[j] == 0))
        if not skipped:
            d0, d1, d2 = separation(x, i, x, j, box)
            ri = radius[i]
            rj = radius[j]
            rr = ri + rj
            if hist[k, H_BONDED] != 0.0 or d0 * d0 + d1 * d1 + d2 * d2 <= rr * rr:
                if cached:
                    jkr = (scales[k, 0], scales[k, 1], scales[k, 2], scales[k, 3])
                else:
                    r_eff = ri * rj / (ri + rj)
                    f_c, a0, delta_c = jkr_scales(r_eff, params[P_E_EFF], params[P_SURFACE_ENERGY])
                    jkr = (r_eff, f_c, a0, delta_c)
                h = (hist[k, 0], hist[k, 1], hist[k, 2], hist[k, 3], hist[k, 4], hist[k, 5],
                     hist[k, 6], hist[k, 7], hist[k, 8])  # the whole row, HIST_SIZE = 9
                f, ti, tj, hn = pair_scaled((d0, d1, d2), (v[i, 0], v[i, 1], v[i, 2]),
                                            (v[j, 0], v[j, 1], v[j, 2]),
                                            (omega[i, 0], omega[i, 1], omega[i, 2]),
                                            (omega[j, 0], omega[j, 1], omega[j, 2]),
                                            (ri, rj, mass[i], mass[j]), jkr, params, h, dt)
                for c in range(3):
                    f_out[k, c] = f[c]
                    ti_out[k, c] = ti[c]
                    tj_out[k, c] = tj[c]
                for c in range(HIST_SIZE):
                    hist[k, c] = hn[c]

    return pair_one


def make_pair_loop(pair_one):
    """Parallel loop over a pair list, ``loop(b, box, pl, active, pa, dt, obstacles=True)`` on
    the records of :mod:`turbagg.particles.records` (Bodies b: x, v, omega, radius, mass;
    PairList pl: pi, pj; PairArrays pa: params, hist, scales and the outputs f_pair, ti_pair,
    tj_pair), ``pair_one`` (:func:`make_pair_one`) per pair. Each pair writes only its own rows
    of the output and history arrays (no scatter, so no race). Pairs with neither particle
    active are skipped and keep their history. A pair with one inactive particle is evaluated
    against it as a fixed obstacle (``obstacles=True``, the default) or skipped like the first
    kind (False: the inactive particles are absent for the active ones). A far, unbonded pair is
    rejected before the law is called. A skipped or rejected pair gets zero results.

    With ``pair_one`` made ``cached`` the loop reads the radius-only constants from
    ``pa.scales`` (:func:`pair_scales`, the engine's path); otherwise it computes them per pair
    (the point tests' path, where ``pa.scales`` is not read)."""

    @numba.njit(cache=True, parallel=True, error_model="numpy", fastmath=FASTMATH)
    def pair_loop(b, box, pl, active, pa, dt, obstacles=True):
        # the records are unpacked outside the parallel loop: a field read inside it costs a
        # reference-count update per pair
        x, v, omega, radius, mass = b.x, b.v, b.omega, b.radius, b.mass
        pi, pj, params, scales = pl.pi, pl.pj, pa.params, pa.scales
        hist, f_out, ti_out, tj_out = pa.hist, pa.f_pair, pa.ti_pair, pa.tj_pair
        for k in numba.prange(pi.shape[0]):
            pair_one(k, pi[k], pj[k], active, x, v, omega, radius, mass, params, scales, hist, f_out, ti_out, tj_out,
                     box, dt, obstacles)

    return pair_loop


@numba.njit(cache=True, inline="always", error_model="numpy")
def gather_one(p, row_ptr, col_ptr, col_pair, f_pair, ti_pair, tj_pair):
    """Force and torque sums (f0, f1, f2, t0, t1, t2) of particle p over its pairs, in the fixed
    CSR order: first its pairs as i (row_ptr), then its pairs as j (col_pair; force reversed,
    its own torque tj). Shared by :func:`gather` and the fused integrator passes."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for k in range(row_ptr[p], row_ptr[p + 1]):
        f0 += f_pair[k, 0]
        f1 += f_pair[k, 1]
        f2 += f_pair[k, 2]
        t0 += ti_pair[k, 0]
        t1 += ti_pair[k, 1]
        t2 += ti_pair[k, 2]
    for q in range(col_ptr[p], col_ptr[p + 1]):
        k = col_pair[q]
        f0 -= f_pair[k, 0]
        f1 -= f_pair[k, 1]
        f2 -= f_pair[k, 2]
        t0 += tj_pair[k, 0]
        t1 += tj_pair[k, 1]
        t2 += tj_pair[k, 2]
    return f0, f1, f2, t0, t1, t2


@numba.njit(cache=True, parallel=True, error_model="numpy")
def gather(pl, pa, active):
    """Per-particle sum of the pair results ``pa.f_pair``, ``pa.ti_pair``, ``pa.tj_pair`` into
    ``pa.force``, ``pa.torque`` (CSR gather over the PairList ``pl``, fixed order:
    bit-identical for any thread count). Pairs are sorted by i, so particle p's pairs as i are
    row_ptr[p]:row_ptr[p+1]; its pairs as j are col_pair[col_ptr[p]:col_ptr[p+1]].
    Inactive particles get zero."""
    force, torque, f_pair, ti_pair, tj_pair = pa.force, pa.torque, pa.f_pair, pa.ti_pair, pa.tj_pair
    row_ptr, col_ptr, col_pair = pl.row_ptr, pl.col_ptr, pl.col_pair
    for p in numba.prange(force.shape[0]):
        if active[p] != 0:
            f0, f1, f2, t0, t1, t2 = gather_one(p, row_ptr, col_ptr, col_pair, f_pair, ti_pair, tj_pair)
        else:
            f0 = f1 = f2 = t0 = t1 = t2 = 0.0
        force[p, 0] = f0
        force[p, 1] = f1
        force[p, 2] = f2
        torque[p, 0] = t0
        torque[p, 1] = t1
        torque[p, 2] = t2


_CACHE = {}


@dataclass(frozen=True)
class ContactLaw:
    """A composed contact law: model names, material, parameter record and compiled kernels.

    ``pair`` is the compiled point law (see :func:`make_pair_function`); ``pair_one`` the work
    of one listed pair with the per-pair constants of :func:`pair_scales`
    (:func:`make_pair_one`: what the engine's loop runs per pair, on the CPU and on the GPU);
    ``pair_loop`` the parallel loop over a pair list, ``pair_loop_cached`` the same loop
    taking the constants (used by the engine); ``key``
    identifies the compiled combination. ``separation_gap(radius)`` is the largest gap at which a
    bonded pair is still in contact (the neighbour search must cover it).
    """

    normal: str
    damping: str
    sliding: str
    rolling: str
    twisting: str
    jkr_break: str
    lever_arm: str
    material: Material
    params: np.ndarray = field(repr=False, compare=False)
    pair: object = field(repr=False, compare=False)
    pair_loop: object = field(repr=False, compare=False)
    pair_loop_cached: object = field(default=None, repr=False, compare=False)
    key: tuple = field(default=(), repr=False, compare=False)
    pair_one: object = field(default=None, repr=False, compare=False)

    @property
    def names(self):
        return {"normal": self.normal, "damping": self.damping, "sliding": self.sliding,
                "rolling": self.rolling, "twisting": self.twisting}

    @property
    def adhesive(self):
        return self.normal == "jkr"

    def separation_gap(self, radius):
        """Gap -delta at which the largest bonded pair separates (0 without adhesion)."""
        if not self.adhesive:
            return 0.0
        return BREAK_RATIOS[self.jkr_break] * largest_separation_distance(self.material, radius)


def build_contact_law(material, normal="jkr", damping="tsuji", sliding="marshall",
                      rolling="marshall", twisting="marshall", jkr_break="delta_c",
                      lever_arm="contact_point"):
    """Validate the model names and build the compiled law. Raises ValueError on an unknown name
    or an inconsistent combination (JKR without surface energy, rolling resistance without
    adhesion, tangential models without a normal force)."""
    names = {"normal": normal, "damping": damping, "sliding": sliding, "rolling": rolling,
             "twisting": twisting}
    if not isinstance(material, Material):
        raise TypeError("material must be a turbagg.particles.material.Material")
    if jkr_break not in BREAK_RATIOS:
        raise ValueError(f"unknown jkr_break {jkr_break!r}; choose one of {sorted(BREAK_RATIOS)}")
    if lever_arm not in LEVER_ARMS:
        raise ValueError(f"unknown lever_arm {lever_arm!r}; choose one of {list(LEVER_ARMS)}")
    problems = combination_problems(names, material.surface_energy)
    if problems:
        raise ValueError("; ".join(problems))
    key = (normal, damping, sliding, rolling, twisting, lever_arm == "contact_point")
    if key not in _CACHE:
        pair, pair_scaled = make_pair_function(NORMAL[normal].fn, DAMPING[damping].fn,
                                               SLIDING[sliding].fn, ROLLING[rolling].fn,
                                               TWISTING[twisting].fn, key[-1])
        pair_one = make_pair_one(pair_scaled, True)
        _CACHE[key] = (pair, make_pair_loop(make_pair_one(pair_scaled, False)), make_pair_loop(pair_one), pair_one)
    pair, loop, loop_cached, pair_one = _CACHE[key]
    alpha = tsuji_alpha(material.restitution)
    values = {"e_eff": material.e_eff, "g_eff": material.g_eff, "surface_energy": material.surface_energy,
              "friction": material.friction, "alpha": alpha, "rolling_angle_crit": material.rolling_angle_crit,
              "break_ratio": BREAK_RATIOS[jkr_break]}
    params = np.array([values[k] for k in PARAM_FIELDS], dtype=np.float64)
    params.setflags(write=False)
    return ContactLaw(normal, damping, sliding, rolling, twisting, jkr_break, lever_arm,
                      material, params, pair, loop, loop_cached, key, pair_one)


def validate_setup(law, radius, density, search_gap, dt_c=None, v_impact=None,
                   min_substeps=20, hist=None):
    """Check a law against a particle set before a run; raise ValueError naming the problem.

    search_gap  neighbour search distance minus r_i + r_j (must cover the separation gap, else
                bonded pairs would silently drop out of the pair list)
    dt_c, v_impact  collision step and impact-speed scale; checked against the stiffest pair
    hist        a history array, checked for HIST_SIZE columns
    """
    gap = law.separation_gap(radius)
    if search_gap < gap:
        raise ValueError(f"neighbour search gap {search_gap:.3g} is below the JKR separation "
                         f"distance {gap:.3g}: bonded pairs would be lost")
    if hist is not None and (hist.ndim != 2 or hist.shape[1] != HIST_SIZE):
        raise ValueError(f"history array must have shape (P, {HIST_SIZE}), got {hist.shape}")
    if dt_c is not None:
        if law.normal == "none":
            return None
        if v_impact is None or not v_impact > 0:
            raise ValueError("checking dt_c needs a positive impact-velocity scale v_impact")
        radius = np.asarray(radius, float)
        density = np.broadcast_to(np.asarray(density, float), radius.shape)
        mass = (4.0 / 3.0) * math.pi * density * radius ** 3
        k = int(np.argmin(mass))
        sc = contact_scales(law.material, radius[k], radius[k], mass[k], mass[k])
        return check_collision_step(dt_c, sc, v_impact, min_substeps)
    return None
