"""turbagg.analysis: agglomerate measures of the paper's §3.2, as pure functions on arrays.

Never imports a solver. Modules: agglomerates (components, unwrapping, R_gyr, φ), fractal (eqs. 28–29
fits), measures (eqs. 27, 30, 31 and the binned distributions), external (contacts from touching,
CSV/HDF5 readers), ensemble (mean ± standard error over realisations, verdicts in SE units),
snapshot (everything for one snapshot), store (analysis.h5), spectra.
"""
from .agglomerates import (
    SPHERE_GYRATION_FACTOR,
    SPHERE_GYRATION_FACTOR_3D,
    AgglomerateTable,
    agglomerate_labels,
    agglomerate_table,
    minimum_image,
    unwrap_positions,
    wrap_positions,
)
from .ensemble import Estimate, Verdict, csv_fields, difference, ensemble_rows, estimate, estimate_series, verdict
from .external import TOUCH_RTOL, ParticleData, infer_contacts, read_particles_csv, read_particles_hdf5
from .fractal import (
    FractalFit,
    InsufficientDataError,
    PowerLawFit,
    fit_binned_volume_fraction,
    fit_fractal_dimension,
    fit_power_law,
    fit_volume_fraction,
)
from .measures import (
    agglomerated_velocity_means,
    log2_bins,
    mean_particles_per_agglomerate,
    moment_by_size,
    phi_distribution,
    rgyr_distribution,
    rgyr_eq27,
    rgyr_weighted,
    second_moment,
    size_distribution_log2,
)
from .snapshot import AnalysisOptions, analyze_snapshot, to_jsonable
from .spectra import nearest_time_index, spectrum_diagnostics
from .store import read_analysis, write_analysis

__all__ = [
    "SPHERE_GYRATION_FACTOR", "SPHERE_GYRATION_FACTOR_3D", "AgglomerateTable", "agglomerate_labels",
    "agglomerate_table", "minimum_image", "unwrap_positions", "wrap_positions",
    "Estimate", "Verdict", "csv_fields", "difference", "ensemble_rows", "estimate", "estimate_series", "verdict",
    "TOUCH_RTOL", "ParticleData", "infer_contacts", "read_particles_csv", "read_particles_hdf5",
    "FractalFit", "InsufficientDataError", "PowerLawFit", "fit_binned_volume_fraction",
    "fit_fractal_dimension", "fit_power_law", "fit_volume_fraction",
    "agglomerated_velocity_means", "log2_bins", "mean_particles_per_agglomerate", "moment_by_size",
    "phi_distribution", "rgyr_distribution", "rgyr_eq27", "rgyr_weighted", "second_moment",
    "size_distribution_log2",
    "AnalysisOptions", "analyze_snapshot", "to_jsonable", "nearest_time_index", "spectrum_diagnostics",
    "read_analysis", "write_analysis",
]
