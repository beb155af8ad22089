"""Numbers derived from a config before anything runs (printed by ``turbagg show``).

Fluid: grid spacing, the largest resolved wavenumber k_max (N/3 with the 2/3 rule, N/2
without), the Kolmogorov scale expected in the forced stationary state (ε ≈ P, so
η ≈ (ν³/P)^¼; physics.md §1) and k_max·η, a CFL estimate, and the forced modes.
Particles: the material in both forms and the contact scales of the stiffest pair. Case: the
dimensionless groups of Table 2 from the turbulence the particles will see.
"""
from __future__ import annotations

import math

import numpy as np

from turbagg.config import RunConfig
from turbagg.fluid.diagnostics import turbulence_scales
from turbagg.fluid.grid import BOX_LENGTH
from turbagg.paper import TABLE1
from turbagg.run.particles import collision_dt, material_from_config

__all__ = ["fluid_derived", "dem_derived", "coupled_derived", "turbulence_statistics", "forced_modes"]

#: The turbulence statistics a case's dimensionless groups are formed from.
STATISTICS = ("q", "epsilon", "u0", "l0", "t_l")


def forced_modes(k_f: float) -> tuple[int, list[int]]:
    """Number of integer wavevectors with 0 < |k| < k_f, and the integer shells they occupy."""
    m = int(math.ceil(k_f))
    r = np.arange(-m, m + 1)
    kx, ky, kz = np.meshgrid(r, r, r, indexing="ij")
    k2 = kx**2 + ky**2 + kz**2
    sel = (k2 > 0) & (k2 < k_f**2)
    shells = sorted({int(s) for s in np.rint(np.sqrt(k2[sel]))})
    return int(sel.sum()), shells


def fluid_derived(cfg: RunConfig) -> dict[str, float | int | list[int] | None]:
    """Resolution and stability estimates of the fluid part of ``cfg``.

    The CFL estimate takes each velocity component's extreme as 3 u0 (u0 from the initial
    energy, or the amplitude for analytic fields), i.e. CFL ≈ 9 u0 Δt/Δx for the definition
    CFL = max(|u|+|v|+|w|) Δt/Δx used by the solver.
    """
    fc, fo = cfg.fluid, cfg.forcing
    dx = BOX_LENGTH / fc.n
    k_max = fc.n / 3 if fc.dealias == "2/3" else fc.n / 2
    if fc.init == "random":
        u0 = math.sqrt(2 * fc.init_energy / 3)
    elif fc.init in ("taylor-green", "taylor-green-2d", "abc"):
        u0 = fc.amplitude
    else:
        u0 = None
    eta = (fc.nu**3 / fo.power) ** 0.25 if fo.power > 0 else None
    n_modes, shells = forced_modes(fo.k_f) if fo.power > 0 else (0, [])
    return {
        "dx": dx,
        "k_max": k_max,
        "eta_estimate": eta,
        "kmax_eta_estimate": k_max * eta if eta else None,
        "u0_initial": u0,
        "cfl_estimate": 9 * u0 * fc.dt / dx if u0 is not None else None,
        "forced_modes": n_modes,
        "forced_shells": shells,
        "steps": max(1, round(cfg.time.t_end / fc.dt)),
    }


def dem_derived(cfg: RunConfig) -> dict[str, float | int | None]:
    """Material in both forms and the contact scales of the stiffest pair (``turbagg show``).

    El and Ad use the velocity scale of the dimensionless input if given, else u0 of Table 1
    (0.285) so that they compare with the paper's Ad_0.
    """
    from turbagg.particles.material import stiffest_pair_scales

    mat = material_from_config(cfg)
    p = cfg.particles
    sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
    U = cfg.contact.velocity_scale or TABLE1["u0"]
    q = p.density * U * U
    dt_c = collision_dt(cfg)
    t_c = sc.t_contact(cfg.contact.impact_velocity)
    n = p.n_per_side ** 3 if p.layout == "lattice" else None
    return {
        "young_modulus": mat.young_modulus,
        "e_eff": mat.e_eff,
        "surface_energy": mat.surface_energy,
        "velocity_scale": U,
        "el": mat.e_eff / q,
        "ad": 2 * mat.surface_energy / (q * 2 * p.radius),
        "f_c": sc.f_c,
        "a0_over_r": sc.a0_over_r,
        "delta_c_over_r": sc.delta_c_over_r,
        "v_capture": sc.v_capture,
        "t_contact": t_c,
        "dt_c": dt_c,
        "substeps_per_contact": t_c / dt_c,
        "n_particles": n,
        "phi_bar": n * (4 / 3) * math.pi * p.radius**3 / BOX_LENGTH**3 if n else None,
    }



def turbulence_statistics(cfg: RunConfig) -> tuple[dict[str, float], str]:
    """(q, epsilon, u0, l0, t_l) the particles will see, and where they come from: the time
    means in ``summary.json`` beside a spin-up checkpoint named by ``fluid.init``, else the
    instantaneous statistics of that checkpoint's field, else the paper's Table 1."""
    import json
    from pathlib import Path

    init = Path(cfg.fluid.init)
    if init.suffix in (".h5", ".hdf5") and init.is_file():
        summary = init.parent / "summary.json"
        if summary.is_file():
            mean = json.loads(summary.read_text()).get("mean", {})
            if all(k in mean for k in STATISTICS):
                return {k: float(mean[k]) for k in STATISTICS}, f"{summary} (time means)"
        import h5py

        from turbagg.fluid.grid import Grid
        from turbagg.fluid import diagnostics as diag

        with h5py.File(init, "r") as f:
            if "fluid/u_hat" in f:
                u_hat = f["fluid/u_hat"][...]
                grid = Grid(u_hat.shape[1], "float64", cfg.fluid.dealias)
                e = diag.mode_energy(grid, u_hat)
                q = float(e.sum())
                eps = float(2 * cfg.fluid.nu * (grid.k2() * e).sum())
                s = turbulence_scales(q, eps, cfg.fluid.nu)
                return {k: s[k] for k in STATISTICS}, f"{init} (instantaneous)"
    return {k: TABLE1[k] for k in STATISTICS}, "Table 1 of the paper"


def coupled_derived(cfg: RunConfig) -> dict[str, float | str]:
    """Dimensionless groups of a particle-laden case (paper §2.3, Table 2; physics.md §0):
    φ̄ = N(4/3)πr³/L³, Z = ρ_pφ̄/(ρ_f(1−φ̄)), τ_p = ρ_p d²/(18μ), St_K = τ_p/τ_η, St_0 = τ_p/T_ℓ,
    Ad = 2γ/(ρ_p U² d) with U = u0 (Ad_0) or u_η (Ad_K), El = E/(ρ_p u0²) with E effective."""
    p = cfg.particles
    nu = cfg.fluid.nu
    stats, source = turbulence_statistics(cfg)
    eps, u0 = stats["epsilon"], stats["u0"]
    kolmogorov = turbulence_scales(stats["q"], eps, nu)
    tau_eta, u_eta = kolmogorov["tau_eta"], kolmogorov["u_eta"]
    d = 2 * p.radius
    tau_p = p.density * d * d / (18 * nu)
    n = p.n_per_side**3 if p.layout == "lattice" else None
    phi_bar = n * (4 / 3) * math.pi * p.radius**3 / BOX_LENGTH**3 if n else None
    mat = material_from_config(cfg)
    gamma = mat.surface_energy
    return {
        "turbulence_source": source,
        "tau_p": tau_p,
        "st_k": tau_p / tau_eta,
        "st_0": tau_p / stats["t_l"],
        "ad_k": 2 * gamma / (p.density * u_eta**2 * d),
        "ad_0": 2 * gamma / (p.density * u0**2 * d),
        "el": mat.e_eff / (p.density * u0**2),
        "phi_bar": phi_bar,
        "z": p.density * phi_bar / (1 - phi_bar) if phi_bar is not None else None,
        "r_p_over_l0": p.radius / stats["l0"],
        "d_over_dx": d / (BOX_LENGTH / cfg.fluid.n),
    }
