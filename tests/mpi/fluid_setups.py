"""The two 32^3 fluids the MPI tests step serially and on ranks: the Taylor-Green vortex
(unforced, nu = 0.01) and forced isotropic turbulence from a seeded random field (the hit64
preset's parameters at 32^3, with a mean flow added so that the k = 0 mode is tested too)."""
import numpy as np

from turbagg.fluid.grid import Grid
from turbagg.fluid.initial import random_field, taylor_green
from turbagg.fluid.solver import FluidSolver

N = 32


def tgv(backend):
    solver = FluidSolver(N, nu=0.01, dt=0.02, backend=backend, threads=1)
    return solver, taylor_green(Grid(N))


def hit(backend):
    solver = FluidSolver(N, nu=0.01, dt=0.01, forcing_power=0.015, k_f=5.0, backend=backend, threads=1)
    u_hat = random_field(Grid(N), seed=1, energy=0.5, k_peak=3.0)
    u_hat[:, 0, 0, 0] = (0.05, -0.02, 0.01)
    return solver, u_hat


SETUPS = {"tgv": tgv, "hit": hit}
