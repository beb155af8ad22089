"""Run records: what the figures need from one run directory, read from its output files only.

A run directory holds ``run.h5`` (written by the simulation: root attribute ``config`` with the
resolved TOML, groups ``timeseries``, ``spectra``, ``snapshots/<index>``) and optionally
``analysis.h5`` (written by ``turbagg analyze``; see :mod:`turbagg.analysis.store`). Agglomerate
measures come from ``analysis.h5`` when present and are otherwise computed from the snapshots with
:func:`turbagg.analysis.analyze_snapshot` (default parameters).

mean_n and rgyr_weighted leave box-spanning agglomerates out; files written before that split
(an analysis.h5 of format version 1, a run.h5 whose timeseries have mean_n but no mean_n_all) hold
them over all agglomerates. Their values are read under the ``*_all`` names
(:func:`turbagg.analysis.read_analysis` for analysis.h5, :func:`_split_legacy` for run.h5), and the
measures without spanning agglomerates are computed from the snapshots.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from turbagg.analysis import analyze_snapshot, read_analysis
from turbagg.analysis.snapshot import SPANNING_EXCLUDED
from turbagg.fluid.grid import BOX_LENGTH

RUN_FILE = "run.h5"
ANALYSIS_FILE = "analysis.h5"


@dataclass
class RunRecord:
    """One run: its config, time series, spectra, snapshot index and (optional) analysis results.

    ``snapshots`` lists (group name, t) in time order; arrays of a snapshot are read on demand by
    :func:`load_snapshot`. ``analysis`` is the :func:`~turbagg.analysis.read_analysis` dict or None.
    """

    run_dir: Path
    config: dict
    coupling_mode: str
    case_name: str
    box_length: float
    timeseries: dict
    spectra: dict | None
    snapshots: list
    analysis: dict | None
    #: Realisations of the case this record stands for in a figure (:func:`representatives`).
    realisations: int = 1
    #: What sets this case apart from others of the same name and coupling in one figure, as
    #: ``section.key=value`` items (:func:`group_realisations`); empty when nothing else shares them.
    variant: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        own = f"{self.case_name} ({self.coupling_mode})"
        if self.variant:
            own = f"{own}, {self.variant}"
        return own if self.realisations == 1 else f"{own}, realisation 1 of {self.realisations}"

    def param(self, section: str, key: str, default=None):
        sec = self.config.get(section, {})
        return sec.get(key, default) if isinstance(sec, dict) else default


def _case_name(config: dict, run_dir: Path) -> str:
    for key in ("case", "name"):
        v = config.get(key)
        if isinstance(v, str):
            return v
        if isinstance(v, dict) and isinstance(v.get("name"), str):
            return v["name"]
    run = config.get("run")
    if isinstance(run, dict) and isinstance(run.get("case"), str):
        return run["case"]
    return run_dir.name


def _split_legacy(ts: dict) -> dict:
    """run.h5 timeseries written before mean_n left box-spanning agglomerates out (no mean_n_all):
    their mean_n and rgyr_weighted are over all agglomerates, so they are returned as the ``*_all``
    series."""
    if "mean_n" not in ts or "mean_n_all" in ts:
        return ts
    ts = dict(ts)
    for k in SPANNING_EXCLUDED:
        if k in ts:
            ts[f"{k}_all"] = ts.pop(k)
    return ts


def _str(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def load_run(run_dir) -> RunRecord:
    """Read ``RUN_DIR/run.h5`` (and ``analysis.h5`` if present) into a :class:`RunRecord`."""
    import h5py

    run_dir = Path(run_dir)
    path = run_dir / RUN_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {RUN_FILE}")
    with h5py.File(path, "r") as f:
        text = _str(f.attrs["config"]) if "config" in f.attrs else ""
        config = tomllib.loads(text) if text else {}
        ts = _split_legacy({k: np.asarray(d[()]) for k, d in f["timeseries"].items()}) if "timeseries" in f else {}
        spectra = None
        if "spectra" in f and all(k in f["spectra"] for k in ("t", "k", "e")):
            spectra = {k: np.asarray(f["spectra"][k][()]) for k in ("t", "k", "e")}
            spectra["e"] = spectra["e"].reshape(len(spectra["t"]), len(spectra["k"]))
        snaps = []
        if "snapshots" in f:
            for name, g in f["snapshots"].items():
                snaps.append((name, float(g.attrs.get("t", np.nan))))
        snaps.sort(key=lambda s: (s[1], s[0]))
    mode = config.get("coupling", {}).get("mode", "unknown") if isinstance(config.get("coupling"), dict) else "unknown"
    if "particles" not in config:
        mode = "fluid only"
    fluid = config.get("fluid", {}) if isinstance(config.get("fluid"), dict) else {}
    box = float(fluid.get("box_length", fluid.get("length", BOX_LENGTH)))
    analysis = read_analysis(run_dir / ANALYSIS_FILE) if (run_dir / ANALYSIS_FILE).is_file() else None
    return RunRecord(run_dir, config, str(mode), _case_name(config, run_dir), box, ts, spectra, snaps, analysis)


def load_snapshot(record: RunRecord, name: str) -> dict:
    """Arrays of snapshot ``name``: x, v, radius, contacts and, when stored, omega, u_fluid,
    strain_rate, agglomerate_id; plus t."""
    import h5py

    with h5py.File(record.run_dir / RUN_FILE, "r") as f:
        g = f["snapshots"][name]
        out = {k: np.asarray(d[()]) for k, d in g.items() if isinstance(d, h5py.Dataset)}
        out["t"] = float(g.attrs.get("t", np.nan))
    if "contacts" not in out:
        out["contacts"] = np.zeros((0, 2), dtype=np.int64)
    return out


def _radius(record: RunRecord, snap: dict):
    if "radius" in snap:
        return snap["radius"]
    r = record.param("particles", "radius")
    if r is None:
        raise KeyError("snapshot has no radius and the config no [particles] radius")
    return float(r)


def computed_result(record: RunRecord, name: str) -> dict:
    """analyze_snapshot of snapshot ``name``, cached on the record."""
    key = ("result", name)
    if key not in record._cache:
        s = load_snapshot(record, name)
        record._cache[key] = analyze_snapshot(
            s["x"], _radius(record, s), s["contacts"], record.box_length,
            v=s.get("v"), u=s.get("u_fluid"), strain_rate=s.get("strain_rate"), t=s["t"],
        )
    return record._cache[key]


def last_result(record: RunRecord) -> dict | None:
    """Agglomerate measures of the last snapshot: from analysis.h5 when it holds the table of its
    last snapshot (and is of the current format: it has mean_n), else computed from run.h5's last
    snapshot; None when neither exists."""
    a = record.analysis
    if a is not None and "mean_n" in a["timeseries"] and a["last_snapshot"] in a["snapshots"]:
        s = a["snapshots"][a["last_snapshot"]]
        if "agglomerates" in s:
            ts = a["timeseries"]
            out = {k: (None if isinstance(v[-1], float) and np.isnan(v[-1]) else v[-1]) for k, v in ts.items()
                   if len(v) and not isinstance(v, list)}
            out.update({k: v for k, v in s.items()})
            tab = dict(s["agglomerates"])
            out["agglomerates"] = tab
            return out
    if record.snapshots:
        return computed_result(record, record.snapshots[-1][0])
    return None


def series(record: RunRecord, name: str):
    """(t, values) of a per-snapshot agglomerate quantity or a run time series, or None.

    Order of preference: analysis.h5 time series, run.h5 ``timeseries``, then computed from every
    snapshot (slow for long runs; run ``turbagg analyze`` first)."""
    a = record.analysis
    if a is not None and name in a["timeseries"]:
        return np.asarray(a["timeseries"]["t"]), np.asarray(a["timeseries"][name], dtype=float)
    if name in record.timeseries and "t" in record.timeseries:
        return np.asarray(record.timeseries["t"]), np.asarray(record.timeseries[name], dtype=float)
    if not record.snapshots:
        return None
    results = [computed_result(record, nm) for nm, _ in record.snapshots]
    if name not in results[0]:
        return None
    t = np.array([r["t"] for r in results])
    y = np.array([np.nan if r[name] is None else float(r[name]) for r in results])
    return t, y


#: Config fields in which realisations of one case differ (their turbulence: the spin-up seed;
#: the particles' seed), or that change how a run executes and what it writes but not its physics
#: (a resume may change ``time.t_end``, ``[output]`` and ``[run]``, the backend). Runs whose configs agree in everything
#: else are realisations of one case; ``fluid.init`` counts by its kind only (a checkpoint file,
#: whichever it is, or the name of an initial field).
REALISATION_FIELDS = (("fluid", "seed"), ("particles", "seed"), ("fluid", "threads"), ("fluid", "fft"),
                      ("time", "t_end"))
#: Config sections left out of the realisation key as a whole.
REALISATION_SECTIONS = ("output", "run")


def _physics(record: RunRecord) -> dict:
    """The run's config with the defaults of the present code filled in (a run written before a
    key existed ran with its default), without :data:`REALISATION_FIELDS` and
    :data:`REALISATION_SECTIONS`, with a checkpoint ``fluid.init`` replaced by ``"<checkpoint>"``.
    A config that the present code no longer accepts (a key since removed) is taken as written."""
    from turbagg.config import ConfigError, validate_config

    try:
        full = validate_config(record.config).model_dump()
    except ConfigError:
        full = record.config
    cfg = {s: dict(v) if isinstance(v, dict) else v for s, v in full.items()
           if s not in REALISATION_SECTIONS}
    for section, key in REALISATION_FIELDS:
        if isinstance(cfg.get(section), dict):
            cfg[section].pop(key, None)
    init = cfg.get("fluid", {}).get("init") if isinstance(cfg.get("fluid"), dict) else None
    if isinstance(init, str) and init.endswith(".h5"):
        cfg["fluid"]["init"] = "<checkpoint>"
    return cfg


def realisation_key(record: RunRecord) -> str:
    """:func:`_physics` of the run as a canonical string."""
    import json

    return json.dumps(_physics(record), sort_keys=True, default=str)


def _flat(cfg: dict, prefix: str = "") -> dict:
    """``{"section.key": value}`` of a nested config."""
    out = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _variants(groups: list[list[RunRecord]]) -> list[str]:
    """For each group, the config entries in which it differs from the other groups of the same
    case name and coupling (``section.key=value``, sorted by key; ``(unset)`` for an entry its
    config lacks), or "" for a group that shares them with no other."""
    flat = [_flat(_physics(g[0])) for g in groups]
    names = [(g[0].case_name, g[0].coupling_mode) for g in groups]
    out = []
    for i, name in enumerate(names):
        same = [j for j, other in enumerate(names) if other == name]
        if len(same) == 1:
            out.append("")
            continue
        keys = sorted({k for j in same for k in flat[j]})
        differ = [k for k in keys if len({repr(flat[j].get(k)) for j in same}) > 1]
        out.append(", ".join(f"{k}={flat[i].get(k, '(unset)')}" for k in differ))
    return out


def group_realisations(records) -> list[list[RunRecord]]:
    """The runs grouped into realisations of one case (:func:`realisation_key`), in the order each
    case first appears. Cases of one name and coupling that differ in their config (a study of
    n_c, say) carry what differs in their :attr:`RunRecord.variant`, so that their labels differ."""
    from dataclasses import replace

    groups: dict[str, list[RunRecord]] = {}
    for r in records:
        groups.setdefault(realisation_key(r), []).append(r)
    grouped = list(groups.values())
    return [g if not v else [replace(r, variant=v, _cache=r._cache) for r in g]
            for g, v in zip(grouped, _variants(grouped))]


def representatives(records) -> list[RunRecord]:
    """The first run of each case (:func:`group_realisations`), labelled with the case's number of
    realisations: what figures of one snapshot's agglomerates draw."""
    from dataclasses import replace

    return [g[0] if len(g) == 1 else replace(g[0], realisations=len(g), _cache=g[0]._cache)
            for g in group_realisations(records)]


def ensemble_series(group, name: str):
    """(t, mean, se, K) of quantity ``name`` over the runs of ``group`` (:func:`series` of each;
    :func:`turbagg.analysis.estimate_series`), or None when no run has it."""
    from turbagg.analysis import estimate_series

    found = [s for s in (series(r, name) for r in group) if s is not None]
    return estimate_series(found) if found else None
