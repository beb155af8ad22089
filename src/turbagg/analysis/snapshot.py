"""Every agglomerate measure of one snapshot, in one call (paper §3.2; physics.md §4).

:func:`analyze_snapshot` is what ``turbagg analyze`` runs per stored snapshot; :mod:`.store` writes
a list of its results to ``analysis.h5``. The result is a plain dict (keys listed in
:data:`SCALAR_KEYS`, :data:`DISTRIBUTION_KEYS`, and ``"agglomerates"``; see docs/analysis.md).
A measure whose input is absent is ``None``; a fit that cannot be made is ``None`` and its
``*_reason`` key says why.

Box-spanning agglomerates (:func:`~turbagg.analysis.agglomerates.spanning_flags`) have no R_gyr. They
are counted (``n_agglomerates``, ``n_spanning``, ``max_n``, ``size_bins``) but left out of the
measures that average over agglomerates or use R_gyr: ``mean_n``, ``rgyr_weighted``, ``rgyr_eq27``,
``rgyr_bins``, ``phi_bins`` and the fits. ``mean_n_all``, ``rgyr_weighted_all`` and ``rgyr_eq27_all``
include them, as the paper's definitions do.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .agglomerates import SPHERE_GYRATION_FACTOR, agglomerate_table
from .fractal import (
    DEFAULT_MIN_COUNT,
    InsufficientDataError,
    fit_binned_volume_fraction,
    fit_fractal_dimension,
    fit_volume_fraction,
)
from .measures import (
    agglomerated_velocity_means,
    mean_particles_per_agglomerate,
    moment_by_size,
    phi_distribution,
    rgyr_distribution,
    rgyr_eq27,
    rgyr_weighted,
    second_moment,
    size_distribution_log2,
)

#: Per-snapshot scalars (float, int or None). rgyr_* are normalised by r_p (R̄_gyr / r_p).
SCALAR_KEYS = (
    "t",
    "n_particles",
    "n_agglomerates",
    "n_in_agglomerates",
    "n_spanning",
    "mean_n",
    "max_n",
    "r_p",
    "rgyr_weighted",
    "rgyr_eq27",
    "v_par",
    "v_rel",
    "penetration",
    "d_f",
    "k_f",
    "d_f_stderr",
    "fit_count",
    "fit_rgyr_min",
    "fit_rgyr_max",
    "phi_0",
    "phi_slope",
    "mean_n_all",
    "rgyr_weighted_all",
    "rgyr_eq27_all",
    "phi_0_binned",
    "phi_slope_binned",
    "phi_binned_count",
)
#: Reason strings, "" when the fit was made.
REASON_KEYS = ("d_f_reason", "phi_fit_reason", "phi_binned_fit_reason")
#: Measures that leave box-spanning agglomerates out; each has a ``<name>_all`` twin that keeps them.
SPANNING_EXCLUDED = ("mean_n", "rgyr_weighted", "rgyr_eq27")
#: What a scalar means where its name cannot say it (analysis.h5 attribute ``description``, the
#: ``notes`` of ``turbagg analyze --json``).
NOTES = {
    "mean_n": "mean N_i over agglomerates, box-spanning ones left out (mean_n_all keeps them)",
    "rgyr_weighted": "sum N_i R_gyr,i / sum N_i / r_p (eq. 27 [fix]), box-spanning agglomerates left out "
                     "(rgyr_weighted_all keeps them)",
    "rgyr_eq27": "sum N_i R_gyr,i / N_agg / r_p (eq. 27 as printed), box-spanning agglomerates left out",
    "mean_n_all": "mean N_i over all agglomerates, box-spanning ones included",
    "rgyr_weighted_all": "sum N_i R_gyr,i / sum N_i / r_p over all agglomerates, box-spanning ones included "
                         "(their R_gyr is not meaningful)",
    "rgyr_eq27_all": "eq. 27 as printed over all agglomerates, box-spanning ones included",
    "phi_slope": "eq. 29 least-squares slope over the agglomerates of the eq. 28 fit; derived from d_f: "
                 "phi_i is N_i times a power of R_gyr,i, so it equals d_f - 3 to round-off (equal radii) "
                 "and does not test eq. 29",
    "phi_slope_binned": "eq. 29 fitted on the bin means of Fig. 7a (ln mean phi on ln R_gyr/r_p bin centre, "
                        "one point per bin); differs from d_f - 3 only by the binning",
}
#: The analysis.h5 attribute ``derived_from`` of a scalar computed from another one.
DERIVED_FROM = {"phi_slope": "d_f"}
#: Binned distributions (dicts of equal-length arrays, or None).
DISTRIBUTION_KEYS = ("size_bins", "rgyr_bins", "phi_bins", "moment_slip_bins", "moment_strain_bins")
#: Columns of the per-agglomerate table (ids ordered by decreasing N).
TABLE_KEYS = ("n", "centroid", "r_gyr", "r_gyr_over_rp", "phi", "spanning", "mu_slip", "mu_strain")


@dataclass(frozen=True)
class AnalysisOptions:
    """How :func:`analyze_snapshot` measures: r_p normalises R_gyr (None: the mean radius);
    min_size the smallest agglomerate (particles); min_fit_count the fewest agglomerates a fit
    is made on; fit_n_min the smallest N_i included in the fits; rgyr_bin_width the width of
    the R_gyr/r_p bins; gyration_factor the sphere term of R_gyr (:mod:`.agglomerates`);
    n_largest how many of the largest agglomerates are listed."""

    r_p: float | None = None
    min_size: int = 2
    min_fit_count: int = DEFAULT_MIN_COUNT
    fit_n_min: int = 2
    rgyr_bin_width: float = 1.0
    gyration_factor: float = SPHERE_GYRATION_FACTOR
    n_largest: int = 5


def analyze_snapshot(x, radius, contacts, box_length: float, v=None, u=None, strain_rate=None, *,
                     t: float | None = None, options: AnalysisOptions | None = None) -> dict:
    """Analyse one snapshot.

    x (N, 3) centres; radius (N,) or scalar; contacts (M, 2) bonded pairs; box_length L;
    v (N, 3) particle velocity; u (N, 3) fluid velocity at the particles; strain_rate (N,)
    S = (2 D:D)^½ at the particles. ``t`` is copied into the result. ``options``: an
    :class:`AnalysisOptions` (default: its defaults).

    Scalars: n_agglomerates, n_spanning, mean_n, max_n, rgyr_weighted (Σ N_i R_i / Σ N_i, the
    default, physics.md §4) and rgyr_eq27 (eq. 27 literally), both / r_p; mean_n, rgyr_weighted and
    rgyr_eq27 leave box-spanning agglomerates out (None when every agglomerate spans the box), their
    ``*_all`` twins keep them; v_par, v_rel, penetration (eq. 30; None without v / u); d_f, k_f,
    fit_count, fit_rgyr_min/max (eq. 28); phi_0, phi_slope (eq. 29 per agglomerate: d_f − 3 to
    round-off, see :mod:`.fractal`); phi_0_binned, phi_slope_binned, phi_binned_count (eq. 29 on the
    bin means of Fig. 7a, over the same agglomerates).
    Distributions: size_bins (log₂ N, all agglomerates), rgyr_bins, phi_bins (mean φ per R_gyr/r_p
    bin; both without box-spanning agglomerates), and mean μ per log₂ N bin of F = |v − u|
    (moment_slip_bins) and F = S (moment_strain_bins), all agglomerates.
    ``agglomerates``: per-agglomerate table (TABLE_KEYS); ``agglomerate_id`` (N,) per particle
    (-1 single); ``largest``: ids of the ``n_largest`` largest agglomerates.
    """
    o = options or AnalysisOptions()
    min_fit_count, fit_n_min, rgyr_bin_width = o.min_fit_count, o.fit_n_min, o.rgyr_bin_width
    x = np.asarray(x, dtype=float)
    tab = agglomerate_table(x, radius, contacts, box_length, r_p=o.r_p, min_size=o.min_size,
                            gyration_factor=o.gyration_factor)
    n_agg = tab.n_agglomerates
    r_over = tab.r_gyr_over_rp
    res: dict = {k: None for k in SCALAR_KEYS}
    res.update({k: "" for k in REASON_KEYS})
    res.update({k: None for k in DISTRIBUTION_KEYS})
    # Measures over agglomerates whose unwrapping is unambiguous (a box-spanning one has no R_gyr);
    # the *_all forms keep every agglomerate. With agglomerates but none left, the mean is undefined.
    ok = ~tab.spanning
    undefined = n_agg > 0 and not ok.any()
    res.update(
        t=None if t is None else float(t),
        n_particles=int(len(x)),
        n_agglomerates=int(n_agg),
        n_in_agglomerates=int(tab.n.sum()),
        n_spanning=int(tab.spanning.sum()),
        mean_n=None if undefined else mean_particles_per_agglomerate(tab.n[ok]),
        max_n=int(tab.n.max()) if n_agg else 0,
        r_p=tab.r_p,
        rgyr_weighted=None if undefined else rgyr_weighted(tab.n[ok], r_over[ok]),
        rgyr_eq27=None if undefined else rgyr_eq27(tab.n[ok], r_over[ok]),
        mean_n_all=mean_particles_per_agglomerate(tab.n),
        rgyr_weighted_all=rgyr_weighted(tab.n, r_over),
        rgyr_eq27_all=rgyr_eq27(tab.n, r_over),
    )
    if v is not None:
        res["v_par"], res["v_rel"], res["penetration"] = agglomerated_velocity_means(v, tab.labels, u)

    try:
        ff = fit_fractal_dimension(tab.n[ok], r_over[ok], min_count=min_fit_count, n_min=fit_n_min)
        res.update(
            d_f=ff.d_f, k_f=ff.k, d_f_stderr=ff.stderr, fit_count=ff.count,
            fit_rgyr_min=ff.rgyr_range[0], fit_rgyr_max=ff.rgyr_range[1],
        )
    except InsufficientDataError as e:
        res["d_f_reason"] = str(e)
        res["fit_count"] = e.count
    try:
        pf = fit_volume_fraction(tab.phi[ok], r_over[ok], tab.n[ok], min_count=min_fit_count, n_min=fit_n_min)
        res.update(phi_0=pf.prefactor, phi_slope=pf.exponent)
    except InsufficientDataError as e:
        res["phi_fit_reason"] = str(e)

    res["size_bins"] = size_distribution_log2(tab.n)
    res["rgyr_bins"] = rgyr_distribution(r_over[ok], rgyr_bin_width)
    res["phi_bins"] = phi_distribution(tab.phi[ok], r_over[ok], rgyr_bin_width)
    # eq. 29 on the bin means (Fig. 7a), over the agglomerates of the eq. 28 fit
    fit_set = ok & (tab.n >= fit_n_min)
    fb = res["phi_bins"] if fit_set.sum() == ok.sum() else phi_distribution(
        tab.phi[fit_set], r_over[fit_set], rgyr_bin_width)
    try:
        bf = fit_binned_volume_fraction(fb["centre"], fb["mean"], fb["count"], min_count=min_fit_count)
        res.update(phi_0_binned=bf.prefactor, phi_slope_binned=bf.exponent, phi_binned_count=bf.count)
    except InsufficientDataError as e:
        res["phi_binned_fit_reason"] = str(e)
        res["phi_binned_count"] = e.count

    mu_slip = mu_strain = None
    if v is not None and u is not None:
        slip = np.linalg.norm(np.asarray(v, dtype=float) - np.asarray(u, dtype=float), axis=1)
        mu_slip = second_moment(tab.x_unwrapped, tab.labels, slip, n_agg)
        res["moment_slip_bins"] = moment_by_size(tab.n, mu_slip)
    if strain_rate is not None:
        mu_strain = second_moment(tab.x_unwrapped, tab.labels, np.asarray(strain_rate, dtype=float), n_agg)
        res["moment_strain_bins"] = moment_by_size(tab.n, mu_strain)

    res["agglomerates"] = {
        "n": tab.n,
        "centroid": tab.centroid,
        "r_gyr": tab.r_gyr,
        "r_gyr_over_rp": r_over,
        "phi": tab.phi,
        "spanning": tab.spanning,
        "mu_slip": mu_slip,
        "mu_strain": mu_strain,
    }
    res["agglomerate_id"] = tab.labels
    res["largest"] = tab.largest(o.n_largest)
    return res


def to_jsonable(result: dict, *, per_particle: bool = False) -> dict:
    """A JSON-serialisable copy of an :func:`analyze_snapshot` result (arrays → lists, NaN → None).
    The per-particle ``agglomerate_id`` is dropped unless ``per_particle``."""

    def conv(o):
        if isinstance(o, dict):
            return {k: conv(v) for k, v in o.items()}
        if isinstance(o, np.ndarray):
            return conv(o.tolist())
        if isinstance(o, (list, tuple)):
            return [conv(v) for v in o]
        if isinstance(o, (np.floating, float)):
            return None if not np.isfinite(o) else float(o)
        if isinstance(o, (np.integer,)):
            return int(o)
        if isinstance(o, np.bool_):
            return bool(o)
        return o

    out = {k: v for k, v in result.items() if per_particle or k != "agglomerate_id"}
    return conv(out)
