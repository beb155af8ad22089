"""A run: its parts (fluid, particles, coupling) composed by :mod:`turbagg.run.compose` under
one protocol (:mod:`turbagg.run.part`), the main loop and its outputs
(:mod:`turbagg.run.simulation`), the numbers derived from a config (:mod:`turbagg.run.derived`),
post-processing of run folders (:mod:`turbagg.run.postprocess`) and studies of several runs
(:mod:`turbagg.run.study`)."""
from turbagg.run.simulation import OutputError, RunError, Simulation, load_run_config

__all__ = ["Simulation", "RunError", "OutputError", "load_run_config"]
