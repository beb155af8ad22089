"""Typed, validated run configuration.

A run is described by one TOML file whose sections mirror the parts of the code: ``[fluid]``,
``[forcing]``, ``[particles]``, ``[contact]``, ``[coupling]``, ``[time]`` and ``[output]``, and
``[run]`` says where it runs (the backend).
Every field, its unit and its default is defined exactly once, here. Unknown keys, wrong types
and out-of-range values are all reported together in one :class:`ConfigError` that names each
offending field by its dotted path (``fluid.nu``).

Units are the paper's dimensionless ones (Dizaji & Marshall, §2.3 and Table 1): box side
L = 2π, fluid density ρ_f = 1, so the kinematic viscosity ν equals the dynamic viscosity μ.

Which parts run is decided by the sections present:

* no ``[particles]`` section: a fluid-only run (the turbulence spin-up);
* ``[particles]`` with ``coupling.mode = "none"``: particles without fluid (pure DEM);
* ``[particles]`` with ``coupling.mode = "one-way"`` or ``"two-way"``: the coupled system.
"""
from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from turbagg.backends import BACKENDS
from turbagg.particles.contact.compose import FAMILIES, LEVER_ARMS, combination_problems
from turbagg.particles.contact.normal import BREAK_RATIOS

__all__ = [
    "ConfigError",
    "RunConfig",
    "FluidConfig",
    "ForcingConfig",
    "ParticlesConfig",
    "ContactConfig",
    "CouplingConfig",
    "TimeConfig",
    "OutputConfig",
    "ExecutionConfig",
    "load_config",
    "config_from",
    "parse_overrides",
    "apply_overrides",
    "validate_config",
    "to_toml",
    "config_reference_markdown",
    "DEFAULT_YOUNG_MODULUS",
    "DEFAULT_SURFACE_ENERGY",
    "SPINUP_FROM_RANDOM",
]

#: Particle Young's modulus when neither it nor el/ad is given: an effective modulus
#: E = E_p/(2(1−σ²)) ≈ 1e6 at σ = 0.3 (physics.md §2.2 [choice]: El ≈ 1.2e6 for the paper's cases).
DEFAULT_YOUNG_MODULUS = 1.82e6
#: Surface energy γ when neither it nor el/ad is given: that of case 2 (physics.md §0).
DEFAULT_SURFACE_ENERGY = 0.2
#: Spin-up of a coupled run whose ``fluid.init`` checkpoint is missing: a random field is spun
#: up for at least this long (about 15 integral times T_ℓ of Table 1) before the particles go in.
SPINUP_FROM_RANDOM = 40.0


def _choice(axis: str):
    """The config choices of a contact axis: the keys of its model table (design rule 2)."""
    return Literal[tuple(FAMILIES[axis])]


class ConfigError(ValueError):
    """Invalid configuration. The message names every offending field by its dotted path."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class FluidConfig(_Section):
    """Pseudo-spectral DNS of the carrier fluid (paper §2.2)."""

    n: int = Field(64, ge=8, description="Grid points per direction (N of the N³ grid); even, ≥ 8.")
    nu: float = Field(0.001, gt=0, description="Kinematic viscosity ν (= dynamic viscosity μ, ρ_f = 1).")
    dt: float = Field(0.005, gt=0, description="Fluid time step Δt_f (the outer step of every run).")
    dealias: Literal["2/3", "none"] = Field("2/3", description="Dealiasing of the nonlinear term: 2/3 rule or none.")
    init: str = Field(
        "random",
        description='Initial velocity: "random" (seeded solenoidal field with spectrum E(k) ∝ k⁴exp(−2(k/k_peak)²)), '
        '"taylor-green", "taylor-green-2d", "abc" (Beltrami), or a path to an HDF5 field or checkpoint.',
    )
    seed: int = Field(0, ge=0, description="Seed of the random initial field.")
    init_energy: float = Field(0.1, gt=0, description='Kinetic energy ½⟨u·u⟩ of the "random" initial field.')
    init_k_peak: float = Field(3.0, gt=0, description='Peak wavenumber of the "random" initial spectrum.')
    amplitude: float = Field(1.0, gt=0, description='Velocity amplitude of the "taylor-green"/"abc" initial fields.')
    dtype: Literal["float64", "float32"] = Field("float64", description="Floating-point precision of the fields.")
    fft: Literal["auto", "pyfftw", "scipy", "numpy"] = Field(
        "auto", description="FFT library; one that is asked for and missing raises. With run.backend = \"cuda\" "
        "only \"auto\" (cuFFT), on MPI ranks only \"auto\" (mpi4py-fft's FFTW)."
    )
    threads: int = Field(0, ge=0, description="Threads for FFTs and kernels; 0 = all cores (on MPI ranks: of "
                         "each rank, 0 = the cores shared out among the ranks).")
    cfl_max: float = Field(1.0, gt=0, description="The run stops with an error when the CFL number exceeds this.")
    spinup: float = Field(
        0.0, ge=0, description="Coupled runs: particle-free spin-up time before the particles are inserted at "
        "t = 0. When fluid.init names a checkpoint that does not exist, the run spins up a random field for "
        f"max(spinup, {SPINUP_FROM_RANDOM:g}) and says so."
    )

    @field_validator("n")
    @classmethod
    def _even(cls, n: int) -> int:
        if n % 2:
            raise ValueError("must be even")
        return n


class ForcingConfig(_Section):
    """Linear low-wavenumber forcing at constant power (eq. 18; physics.md §1)."""

    power: float = Field(0.0, ge=0, description="Injected power P; C = P/(2 E_low). 0 switches forcing off.")
    k_f: float = Field(5.0, gt=0, description="Forcing acts on modes with 0 < |k| < k_f (strict).")


class ParticlesConfig(_Section):
    """Initial particle set (paper §3: a uniform lattice)."""

    layout: Literal["lattice", "file"] = Field("lattice", description="Initial positions: n³ lattice or a file.")
    n_per_side: int = Field(36, ge=1, description="Lattice particles per side (36 → 46,656 as in the paper).")
    init: str | None = Field(None, description='Particle file (.csv or .h5) when layout = "file".')
    radius: float = Field(0.02, gt=0, description="Particle radius r_p (a file's radius column overrides it).")
    density: float = Field(10.0, gt=0, description="Particle density ρ_p (fluid density is 1).")
    velocity_std: float = Field(
        0.0, ge=0, description="Lattice only, runs without fluid: Gaussian initial velocities of this standard "
        "deviation per component (mean removed); coupled runs start at the fluid velocity."
    )
    seed: int = Field(0, ge=0, description="Seed of the random initial particle velocities.")

    @model_validator(mode="after")
    def _file_needs_init(self) -> "ParticlesConfig":
        if self.layout == "file" and not self.init:
            raise ValueError('layout = "file" needs init = "path/to/particles.csv"')
        return self


class ContactConfig(_Section):
    """Adhesive contact law (paper eqs. 9–14; physics.md §2.2), composed from named sub-models."""

    normal: _choice("normal") = Field("jkr", description="Normal elastic(-adhesive) model.")
    damping: _choice("damping") = Field("tsuji", description="Normal dissipation model.")
    sliding: _choice("sliding") = Field("marshall", description="Sliding resistance model.")
    rolling: _choice("rolling") = Field("marshall", description="Rolling resistance model.")
    twisting: _choice("twisting") = Field(
        "marshall", description="Twisting resistance model; marshall_mindlin uses the 13 % lower Mindlin-traction "
        "limit 3πa F_s,crit/16 instead of (2/3)a F_s,crit (physics.md §2.2, unconfirmed)."
    )
    lever_arm: Literal[LEVER_ARMS] = Field(
        "contact_point", description="Lever arm of the tangential force: d·r_i/(r_i+r_j) to the contact point "
        "(default; conserves angular momentum exactly) or r_i as physics.md writes it (differs by O(δ/r))."
    )
    young_modulus: float | None = Field(
        None, gt=0, description=f"Particle Young's modulus E_p; default {DEFAULT_YOUNG_MODULUS:g}, i.e. effective modulus "
        "E = E_p/(2(1−σ²)) ≈ 1e6 (physics.md §2.2). Give either this and surface_energy, or el and ad."
    )
    poisson: float = Field(0.3, gt=-1, lt=0.5, description="Particle Poisson ratio σ.")
    surface_energy: float | None = Field(
        None, ge=0, description=f"Surface energy γ per surface (pull-off force 3πγR); default {DEFAULT_SURFACE_ENERGY:g}."
    )
    el: float | None = Field(None, gt=0, description="Elasticity number El = E/(ρ_p U²) (eq. 24), E effective.")
    ad: float | None = Field(None, ge=0, description="Adhesion number Ad = 2γ/(ρ_p U² d) (eq. 22).")
    velocity_scale: float | None = Field(None, gt=0, description="U of el and ad (u0 for Ad_0, u_η for Ad_K).")
    impact_velocity: float = Field(
        1.0, gt=0, description="Largest expected impact speed; the collision step must resolve the Hertz "
        "contact time at this speed with ≥ 20 sub-steps."
    )
    friction: float = Field(0.3, ge=0, description="Sliding friction coefficient μ_f.")
    restitution: float = Field(0.0, ge=0, le=1, description="Restitution coefficient e of the Tsuji damping.")
    rolling_angle_crit: float = Field(0.01, gt=0, description="Critical rolling angle θ_crit (rad).")
    jkr_break: Literal[tuple(BREAK_RATIOS)] = Field(
        "delta_c", description="JKR separation: at δ = −δ_c (default) or at maximum tension δ = −0.4807δ_c."
    )


    @model_validator(mode="after")
    def _one_material_form(self) -> "ContactConfig":
        dimless = [k for k in ("el", "ad", "velocity_scale") if getattr(self, k) is not None]
        physical = [k for k in ("young_modulus", "surface_energy") if getattr(self, k) is not None]
        if dimless and len(dimless) < 3:
            raise ValueError("el, ad and velocity_scale go together")
        if dimless and physical:
            raise ValueError(f"give either {' and '.join(physical)} or el/ad/velocity_scale, not both")
        if self.surface_energy is not None or self.ad is not None:
            gamma, what = ((self.surface_energy, "surface_energy") if self.surface_energy is not None
                           else (self.ad, "ad"))
        else:
            gamma, what = DEFAULT_SURFACE_ENERGY, "surface_energy (default)"
        names = {axis: getattr(self, axis) for axis in FAMILIES}
        problems = combination_problems(names, gamma, what)
        if problems:
            raise ValueError("; ".join(problems))
        return self


class CouplingConfig(_Section):
    """Fluid–particle coupling (paper eqs. 6–8, 19; physics.md §2.1, §3)."""

    mode: Literal["none", "one-way", "two-way"] = Field(
        "one-way", description="none: particles without fluid; one-way; two-way (point-force reaction, eq. 19)."
    )
    kernel: Literal["roma", "uniform"] = Field("roma", description="Force-spreading kernel of two-way coupling.")
    interpolation: Literal["trilinear", "lagrange4"] = Field(
        "lagrange4", description="Interpolation of fluid quantities to particle centres."
    )
    lift: bool = Field(True, description="Saffman and Magnus lift forces on.")
    drag_crowding: bool = Field(True, description="Di Felice crowding correction of the drag (eq. 7).")
    phi_radius: float = Field(
        4.0, gt=0, description="Local volume fraction for the crowding correction: other particles within this "
        "many radii of the centre (physics.md §2.1 [choice])."
    )
    phi_update: Literal["particle_step", "fluid_step"] = Field(
        "particle_step", description="When the local volume fraction is recomputed: every particle step (with the "
        "forces), or once per fluid step at its start and held, like the frozen fluid field (about 10x cheaper; "
        "[choice], see turbagg.coupling.stepper)."
    )
    initial_velocity: Literal["fluid", "rest"] = Field(
        "fluid", description="How the particles of a new coupled run start: with the fluid, v = u(X) and "
        "Ω = ω(X)/2 (physics.md [choice]), or at rest, v = Ω = 0 (the paper does not say which)."
    )


class TimeConfig(_Section):
    """Run length and the multiple-time-step levels Δt_p = Δt_f/n_p, Δt_c = Δt_p/n_c."""

    t_end: float = Field(1.0, gt=0, description="Simulated end time.")
    particle_substeps: int = Field(10, ge=1, description="Particle steps per fluid step (n_p).")
    collision_substeps: int = Field(40, ge=1, description="Collision sub-steps per particle step (n_c).")


class OutputConfig(_Section):
    """Output schedules (simulated-time intervals are rounded to whole fluid steps)."""

    interval: float = Field(0.1, gt=0, description="Simulated time between timeseries samples.")
    spectrum_interval: float = Field(1.0, gt=0, description="Simulated time between energy spectra.")
    snapshot_interval: float = Field(1.0, gt=0, description="Simulated time between particle snapshots.")
    field_interval: float = Field(
        25.0, gt=0, description="Simulated time between fluid velocity fields in fields.h5 (for ParaView via "
        "run.xdmf; (N,N,N,3) float32, 25 MB each at 128³)."
    )
    checkpoint_interval: float = Field(10.0, gt=0, description="Simulated time between checkpoints.")
    checkpoint_wall: float = Field(600.0, gt=0, description="Wall-clock seconds between checkpoints.")
    average_from: float = Field(0.0, ge=0, description="Start of the averaging window of summary.json.")
    progress: bool = Field(True, description="Show a progress bar (simulated time, steps/s, ETA).")


class ExecutionConfig(_Section):
    """Where the run executes; it does not change what is simulated."""

    backend: Literal[tuple(BACKENDS)] = Field(
        "cpu", description='Backend of the kernels, FFTs and arrays: "cpu" (numba, pyFFTW), "cuda" (one GPU: '
        'CuPy, cuFFT, numba-cuda; install the [cuda] extra) or "mpi" (the CPU kernels on MPI ranks, each holding a '
        'slab of the fields, with mpi4py-fft; install the [mpi] extra; in a coupled run every rank holds all '
        'particles, a run of particles alone decomposes them in space). A run started by mpiexec on more than one rank takes "mpi" for "cpu". A backend that is '
        "asked for and missing is an error."
    )


class RunConfig(_Section):
    """A whole run. Sections absent from the file take their defaults; ``particles`` and
    ``contact`` are absent for a fluid-only run."""

    name: str = Field("", description="Case name (default: the preset or file name); used in legends.")
    description: str = Field("", description="One-line description (shown by `turbagg cases`).")
    fluid: FluidConfig = Field(default_factory=FluidConfig)
    forcing: ForcingConfig = Field(default_factory=ForcingConfig)
    particles: ParticlesConfig | None = None
    contact: ContactConfig | None = None
    coupling: CouplingConfig = Field(default_factory=CouplingConfig)
    time: TimeConfig = Field(default_factory=TimeConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    run: ExecutionConfig = Field(default_factory=ExecutionConfig)

    @model_validator(mode="after")
    def _consistent(self) -> "RunConfig":
        if self.particles is not None and self.contact is None:
            self.contact = ContactConfig()
        if self.run.backend != "cpu" and self.fluid.fft != "auto":
            raise ValueError(f'fluid.fft = "{self.fluid.fft}" is a CPU FFT library; with run.backend = '
                             f'"{self.run.backend}" leave fluid.fft = "auto"')
        return self

    @property
    def kind(self) -> Literal["fluid", "dem", "coupled"]:
        """Which parts run: fluid only, particles only, or both."""
        if self.particles is None:
            return "fluid"
        return "dem" if self.coupling.mode == "none" else "coupled"


# --------------------------------------------------------------------------------------------
# Loading, overrides and error messages
# --------------------------------------------------------------------------------------------

def _format_errors(err: ValidationError, source: str) -> str:
    lines = [f"invalid configuration ({source}): {err.error_count()} problem(s)"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        else:
            msg = e["msg"]
            if msg.startswith("Value error, "):
                msg = msg[len("Value error, "):]
        got = e.get("input")
        if e["type"] != "extra_forbidden" and not isinstance(got, dict):
            msg += f" (got {got!r})"
        lines.append(f"  {loc}: {msg}")
    return "\n".join(lines)


def validate_config(data: dict[str, Any], source: str = "config") -> RunConfig:
    """Validate a nested dict into a :class:`RunConfig`; raise :class:`ConfigError` naming
    every offending field."""
    try:
        return RunConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from None


def parse_overrides(items: list[str] | None) -> list[tuple[str, Any]]:
    """Parse ``key.path=value`` strings; the value is read as a TOML value (numbers, booleans,
    quoted strings, arrays) and otherwise taken as a bare string."""
    out: list[tuple[str, Any]] = []
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected dotted.key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not p for p in key.split(".")):
            raise ConfigError(f"--set {item!r}: empty key")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out.append((key, value))
    return out


def apply_overrides(data: dict[str, Any], overrides: list[tuple[str, Any]]) -> dict[str, Any]:
    """Return a copy of the nested dict with the dotted-key overrides applied."""
    import copy

    data = copy.deepcopy(data)
    for key, value in overrides:
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {key}: {p} is not a section")
            node = child
        node[parts[-1]] = value
    return data


def cases_dir() -> Path:
    """Folder of the presets shipped inside the package."""
    return Path(__file__).parent / "cases"


def list_cases() -> list[tuple[str, str]]:
    """(name, description) of every shipped preset, sorted naturally (case2 before case10)."""
    import re

    def natural(p: Path):
        return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.stem)]

    out = []
    for p in sorted(cases_dir().glob("*.toml"), key=natural):
        with open(p, "rb") as fh:
            out.append((p.stem, tomllib.load(fh).get("description", "")))
    return out


def resolve_source(name_or_file: str | Path) -> Path:
    """A preset name (``hit128``) or a path to a TOML file: a name ending in ``.toml`` or naming
    an existing file (a folder is never a config file: a run folder named like a preset leaves
    the preset usable). A name that is both a preset and a file is read as the file, and a
    line on stderr says so."""
    p = Path(name_or_file)
    preset = cases_dir() / f"{name_or_file}.toml"
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise ConfigError(f"no such config file: {p}")
        if p.suffix != ".toml" and preset.is_file():
            print(f"turbagg: {name_or_file!r} is both a preset and a file here; reading the file {p}",
                  file=sys.stderr)
        return p
    if not preset.is_file():
        names = ", ".join(n for n, _ in list_cases())
        raise ConfigError(f"unknown case {name_or_file!r}; presets: {names}")
    return preset


def load_raw(name_or_file: str | Path) -> tuple[dict[str, Any], str]:
    """Read the TOML of a preset or file without validating it; returns (data, source)."""
    path = resolve_source(name_or_file)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    return data, str(path)


def load_config(name_or_file: str | Path, overrides: list[str] | None = None) -> RunConfig:
    """Load a preset or TOML file, apply ``--set`` overrides (``"time.t_end=2"`` strings), and
    validate the result."""
    return config_from(name_or_file, dict(parse_overrides(overrides)))


def config_from(name_or_file: str | Path, values: dict[str, Any] | None = None) -> RunConfig:
    """Load a preset or TOML file, set the dotted keys of ``values`` (``{"time.t_end": 2.0}``),
    and validate the result (the Python form of :func:`load_config`)."""
    data, source = load_raw(name_or_file)
    data.setdefault("name", Path(source).stem)
    data = apply_overrides(data, list((values or {}).items()))
    return validate_config(data, source)


# --------------------------------------------------------------------------------------------
# TOML output and the reference table
# --------------------------------------------------------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v) or math.isnan(v):
            raise ValueError("non-finite value in config")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(cfg: RunConfig) -> str:
    """The fully resolved config as TOML (every field written; ``tomllib`` reads it back to an
    equal :class:`RunConfig`)."""
    data = cfg.model_dump()
    lines = []
    top = {k: v for k, v in data.items() if not isinstance(v, dict) and v is not None}
    for k, v in top.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for section, values in data.items():
        if not isinstance(values, dict):
            continue
        lines.append("")
        lines.append(f"[{section}]")
        for k, v in values.items():
            if v is None:
                continue
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def config_from_toml_text(text: str, source: str = "config") -> RunConfig:
    """Validate a TOML string (e.g. the ``config`` attribute of an output file)."""
    return validate_config(tomllib.loads(text), source)


def config_reference_markdown() -> str:
    """The table of every config field, type, default and meaning (docs/config.md is this)."""
    sections = [
        ("", RunConfig),
        ("fluid", FluidConfig),
        ("forcing", ForcingConfig),
        ("particles", ParticlesConfig),
        ("contact", ContactConfig),
        ("coupling", CouplingConfig),
        ("time", TimeConfig),
        ("output", OutputConfig),
        ("run", ExecutionConfig),
    ]
    out = []
    for name, model in sections:
        out.append(f"### `[{name}]`" if name else "### top level")
        out.append("")
        out.append(" ".join((model.__doc__ or "").strip().split("\n\n")[0].split()))
        out.append("")
        out.append("| key | type | default | meaning |")
        out.append("|---|---|---|---|")
        for key, f in model.model_fields.items():
            if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
                continue
            if key in ("particles", "contact") and model is RunConfig:
                continue
            ann = str(f.annotation).replace("typing.", "").replace("<class '", "").replace("'>", "")
            default = f.get_default(call_default_factory=True)
            out.append(f"| `{key}` | `{ann}` | `{default!r}` | {f.description or ''} |")
        out.append("")
    return "\n".join(out)
