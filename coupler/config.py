"""Run configuration: typed, frozen dataclasses in SI units, validated once at the edge.

A TOML file has one table per dataclass below (all optional, defaults are the paper's
Table 1 where it gives a value).  ``load_config(path)`` rejects unknown sections and keys
and impossible values *before* LIGGGHTS starts, with a message naming the key::

    ConfigError: [specimen] min_diameter = -1e-06: must be positive

Sections
--------
``[run]``        output directory and random seed.
``[specimen]``   particle count and size distribution, density, confining stress,
                 preparation (consolidation) controls.
``[material]``   contact model (``hysteretic`` = edinburgh/stiffness, ``linear`` =
                 hooke/stiffness) and its parameters (Table 1).
``[dem]``        DEM time step: safety factor on T_min of Eqs. (25)-(26) or an override.
``[biaxial]``    platen velocity (or target inertial number), final axial strain,
                 snapshots, sampling and platen-control settings.
``[fluid]``      LBM fluid (Table 1): viscosity, density, grid spacing and exactly one of
                 ``tau`` / ``compressibility``.
``[coupling]``   B-value test and coupled-run settings.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from coupler import materials
from coupler.materials import ContactMaterial
from lbm.solids import MAX_REMAP_DISTANCE


class ConfigError(ValueError):
    """A configuration value is unknown or impossible; the message names the key."""


def _fail(section: str, key: str, value, why: str) -> typing.NoReturn:
    raise ConfigError(f"[{section}] {key} = {value!r}: {why}")


def _positive(section: str, obj, *keys: str) -> None:
    for key in keys:
        value = getattr(obj, key)
        if value is not None and not (value > 0 and math.isfinite(value)):
            _fail(section, key, value, "must be positive")


def _in_open_unit(section: str, obj, *keys: str) -> None:
    for key in keys:
        value = getattr(obj, key)
        if not 0.0 < value < 1.0:
            _fail(section, key, value, "must lie strictly between 0 and 1")


@dataclass(frozen=True)
class RunConfig:
    """Where results go and how randomness is seeded."""

    output_dir: str = "runs/demo"
    """Directory for the specimen, the results (HDF5, PNG, VTK) and LIGGGHTS logs."""
    seed: int = 1
    """Seed of the particle-size draw and the placement jitter (reproducible specimens)."""

    def __post_init__(self):
        if not self.output_dir:
            _fail("run", "output_dir", self.output_dir, "must be a non-empty path")
        existing = Path(self.output_dir).absolute()
        while not existing.exists():        # the part of the path that is there already
            existing = existing.parent
        if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
            what = "is a file" if existing.is_file() else "is not writable"
            _fail("run", "output_dir", self.output_dir,
                  f"cannot be used: {existing} {what}; give a directory that can be written")
        if self.seed < 0:
            _fail("run", "seed", self.seed, "must be a non-negative integer")

    @property
    def path(self) -> Path:
        return Path(self.output_dir)


DISTRIBUTIONS = ("uniform_diameter", "uniform_volume")


@dataclass(frozen=True)
class SpecimenConfig:
    """The specimen and its preparation (paper Section 3)."""

    n_particles: int = 9409
    min_diameter: float = 0.71e-6
    """m (Table 1)."""
    max_diameter: float = 1.42e-6
    """m (Table 1)."""
    distribution: str = "uniform_diameter"
    """``uniform_diameter`` (d uniform in [min, max]) or ``uniform_volume`` (d^3 uniform)."""
    density: float = 2650.0
    """Grain density rho_s, kg/m^3 (not in Table 1: quartz)."""
    thickness_factor: float = 1.1
    """Slab thickness in z as a multiple of ``max_diameter`` (centres lie in its mid-plane);
    rounded up so that the slab is a whole number of lattice cells ``[fluid] dx`` thick."""
    confining_stress: float = 50.0
    """Isotropic consolidation stress sigma_c, Pa.  With Table 1's K^n the mean overlap of
    loaded contacts is ~ sigma_c L_z / K^n of the diameter: 7e-3 at 50 Pa (1.5e-2 at 100 Pa,
    measured), inside the usual 1e-3..1e-2 of rigid-grain DEM."""
    target_porosity: float = 0.15
    """Table 1's 2D porosity; reported next to the achieved value."""
    placement_gap: float = 0.05
    """Loose grid spacing is ``max_diameter * (1 + placement_gap)``; the gap holds the jitter."""
    consolidation_friction: float = 0.0
    """Inter-particle friction during consolidation (0 gives the densest packing)."""
    force_ratio_tolerance: float = 1e-3
    """Equilibrium: mean unbalanced particle force / mean contact force below this."""
    kinetic_ratio_tolerance: float = 1e-4
    """Equilibrium: kinetic energy / elastic contact energy below this."""
    stress_tolerance: float = 0.01
    """Equilibrium: every wall stress within this relative error of its target."""
    compressibility_increment_rel: float = 0.05
    """Relative isotropic stress increment of the drained C_s measurement."""
    max_consolidation_time: float = 0.05
    """Simulated-time cap on each equilibration stage, s."""

    def __post_init__(self):
        s = "specimen"
        if self.n_particles < 2:
            _fail(s, "n_particles", self.n_particles, "must be at least 2")
        _positive(
            s,
            self,
            "min_diameter",
            "max_diameter",
            "density",
            "confining_stress",
            "force_ratio_tolerance",
            "kinetic_ratio_tolerance",
            "stress_tolerance",
            "compressibility_increment_rel",
            "max_consolidation_time",
            "placement_gap",
        )
        if self.min_diameter > self.max_diameter:
            _fail(
                s,
                "min_diameter",
                self.min_diameter,
                f"must not exceed max_diameter = {self.max_diameter!r}",
            )
        if self.distribution not in DISTRIBUTIONS:
            _fail(s, "distribution", self.distribution, f"choose one of {DISTRIBUTIONS}")
        if self.thickness_factor <= 1.0:
            _fail(
                s,
                "thickness_factor",
                self.thickness_factor,
                "must exceed 1 so that periodic images never touch",
            )
        _in_open_unit(
            s, self, "target_porosity", "stress_tolerance", "compressibility_increment_rel"
        )
        if self.consolidation_friction < 0:
            _fail(
                s, "consolidation_friction", self.consolidation_friction, "must be zero or positive"
            )

    @property
    def thickness(self) -> float:
        """Slab thickness L_z, m."""
        return self.thickness_factor * self.max_diameter


MODELS = ("hysteretic", "linear")
ROLLING_MODELS = ("epsd2", "epsd3", "cdt", "off")


@dataclass(frozen=True)
class MaterialConfig:
    """Contact law, Eqs. (6)-(8), with Table 1's parameters."""

    model: str = "hysteretic"
    """``hysteretic`` (Walton-Braun, edinburgh/stiffness) or ``linear`` (hooke/stiffness)."""
    normal_stiffness: float = 1.43e-2
    """K^n, N/m (Table 1)."""
    shear_stiffness: float = 2.86e-3
    """K^s, N/m (Table 1; the hysteretic model of this LIGGGHTS build uses K^s = K^n)."""
    restitution: float = 0.1
    """e (Table 1); the hysteretic model sets E_r = 1/e^2 (Eq. 6)."""
    friction: float = 0.5
    """tan(phi) of Eq. (7) (Table 1)."""
    rolling_model: str = "epsd2"
    """Rolling resistance of Eq. (8): ``epsd2``, ``epsd3``, ``cdt`` or ``off``."""
    rolling_friction: float = 0.1
    """mu_r, rolling moment cap mu_r R* |f^n| (Eq. 8; not in the paper)."""

    def __post_init__(self):
        s = "material"
        if self.model not in MODELS:
            _fail(s, "model", self.model, f"choose one of {MODELS}")
        if self.rolling_model not in ROLLING_MODELS:
            _fail(s, "rolling_model", self.rolling_model, f"choose one of {ROLLING_MODELS}")
        _positive(s, self, "normal_stiffness", "shear_stiffness")
        if not 0.0 < self.restitution < 1.0:
            _fail(s, "restitution", self.restitution, "must lie strictly between 0 and 1")
        for key in ("friction", "rolling_friction"):
            if getattr(self, key) < 0:
                _fail(s, key, getattr(self, key), "must be zero or positive")


@dataclass(frozen=True)
class DemConfig:
    """DEM time step, Eqs. (25)-(26)."""

    safety_factor: float = 0.1
    """Time step = safety_factor * T_min, T_min = 2 pi / omega_max (Eq. 26)."""
    timestep: float | None = None
    """Explicit time step, s; must not exceed the stability limit T_min / pi."""

    def __post_init__(self):
        _positive("dem", self, "safety_factor", "timestep")
        if self.safety_factor > 1.0 / math.pi:
            _fail(
                "dem",
                "safety_factor",
                self.safety_factor,
                "must not exceed 1/pi (explicit stability limit 2/omega_max)",
            )


@dataclass(frozen=True)
class BiaxialConfig:
    """Biaxial shearing (Section 3, Fig. 3a)."""

    axial_strain_final: float = 0.12
    """Final axial (vertical) strain, compression positive."""
    platen_velocity: float | None = None
    """V_N of each of the top and bottom platens, m/s (give this or ``inertial_number``)."""
    inertial_number: float | None = None
    """Target I = gamma_dot d_mean sqrt(rho_s / p) at the start; sets V_N (1e-3 when
    neither this nor ``platen_velocity`` is given)."""
    snapshot_strains: tuple[float, ...] = (0.0, 0.02, 0.05, 0.10)
    """Axial strains at which particle snapshots are stored."""
    sample_strain: float = 1e-3
    """Axial-strain interval between time-series samples (also sampled: each snapshot strain
    and the final strain, which the runs stop at)."""
    control_steps: int = 50
    """DEM steps between platen-control updates."""
    servo_gain: float = 0.6
    """Dimensionless gain of the stress-controlled platens (also in preparation): about the
    fraction of the force error removed per stress-wave crossing of the specimen (see
    ``coupler.platens``); 0.2-1.0 were stable, 0.6 is the default."""

    def __post_init__(self):
        s = "biaxial"
        _positive(
            s,
            self,
            "axial_strain_final",
            "platen_velocity",
            "inertial_number",
            "sample_strain",
            "servo_gain",
        )
        if self.axial_strain_final >= 0.5:
            _fail(s, "axial_strain_final", self.axial_strain_final, "must be below 0.5")
        if self.platen_velocity is not None and self.inertial_number is not None:
            _fail(
                s,
                "platen_velocity",
                self.platen_velocity,
                "give exactly one of platen_velocity and inertial_number",
            )
        if self.platen_velocity is None and self.inertial_number is None:
            object.__setattr__(self, "inertial_number", 1e-3)
        if self.control_steps < 1:
            _fail(s, "control_steps", self.control_steps, "must be a positive integer")
        if self.servo_gain > 1.0:
            _fail(s, "servo_gain", self.servo_gain, "must not exceed 1 (unstable servo)")
        for value in self.snapshot_strains:
            if not 0.0 <= value <= self.axial_strain_final:
                _fail(
                    s,
                    "snapshot_strains",
                    list(self.snapshot_strains),
                    f"every strain must lie in [0, axial_strain_final = {self.axial_strain_final}]",
                )


FLUID_SCHEMES = ("aa", "pull")
FLUID_PRECISIONS = ("fp64", "fp32")


@dataclass(frozen=True)
class FluidConfig:
    """LBM fluid (Table 1); exactly one of ``tau`` and ``compressibility`` (Eq. 19)."""

    viscosity: float = 1.12e-3
    """Dynamic viscosity mu, Pa s."""
    density: float = 1000.0
    """rho_f, kg/m^3."""
    dx: float = 0.123e-6
    """Grid spacing, m."""
    tau: float | None = None
    """BGK relaxation time (lattice units)."""
    compressibility: float | None = None
    """Fluid compressibility beta = 3 dt^2 / (rho dx^2), 1/Pa."""
    scheme: str = "aa"
    """Lattice population storage (:class:`lbm.solver.FluidSolver`,
    :class:`lbm.parallel.ParallelFluid`): ``aa`` one grid advanced in place (faster), or
    ``pull`` two grids. Serial and MPI runs of the same scheme agree to round-off."""
    precision: str = "fp64"
    """Storage and arithmetic of the lattice populations: ``fp64``, or ``fp32`` (the
    shifted populations ``f - w`` in float32, so that the small density deviations of an
    undrained test keep their digits; the platen pass and the force sums stay fp64). fp32
    moves half the bytes and holds 0.6 of the memory: an LBM step of the paper's lattice
    took 0.72-0.81 of the fp64 step, the demo's coupled step 0.78-0.84. The undrained demo
    to 1% strain ends within 2.5e-6 of the fp64 run in p', q and the pore pressure, with
    the fluid mass between the platens kept to 3.9e-11 (``docs/lbm.md``, Precision)."""

    grid_offset: tuple[float, ...] = (0.0, 0.0)
    """Shift of the lattice nodes against the specimen, in cells along x and y, each in
    [0, 1) (:func:`coupler.fluid.lattice_box`). At the paper's resolution the grid's place
    within a cell changes a coupled run by several per cent (``docs/status.md``): runs at a
    few offsets measure that spread; runs to be compared keep one offset."""

    def __post_init__(self):
        _positive("fluid", self, "viscosity", "density", "dx", "compressibility")
        if len(self.grid_offset) != 2 or not all(0.0 <= v < 1.0 for v in self.grid_offset):
            _fail("fluid", "grid_offset", list(self.grid_offset),
                  "must be two shifts in cells (x, y), each in [0, 1)")
        if self.scheme not in FLUID_SCHEMES:
            _fail("fluid", "scheme", self.scheme, f"must be one of {', '.join(FLUID_SCHEMES)}")
        if self.precision not in FLUID_PRECISIONS:
            _fail("fluid", "precision", self.precision,
                  f"must be one of {', '.join(FLUID_PRECISIONS)}")
        if self.tau is None and self.compressibility is None:
            object.__setattr__(self, "tau", 1.0)
        if self.tau is not None and self.compressibility is not None:
            _fail("fluid", "tau", self.tau, "give only one of tau and compressibility")
        if self.tau is not None and self.tau <= 0.5:
            _fail("fluid", "tau", self.tau, "must exceed 0.5 (positive viscosity)")


PLATEN_FLUID_STRESS = ("pore_pressure", "momentum_exchange")


@dataclass(frozen=True)
class CouplingConfig:
    """B-value test and coupled DEM-LBM runs (Section 4)."""

    bvalue_compressibilities: tuple[float, ...] = (9.65e-7, 2.70e-6, 7.39e-6, 1.50e-5, 2.40e-5)
    """Fluid compressibilities of the B-value sweep, 1/Pa (Table 2)."""
    bvalue_stress_increment_rel: float = 0.05
    """Isotropic total-stress increment of the B-value test, relative to sigma_c."""
    mach_limit: float = 0.1
    """Largest allowed lattice Mach number of any solid velocity."""
    checkpoint_interval: int = 10000
    """Lattice steps between checkpoints."""
    initial_pore_pressure: float = 0.0
    """Pressure the fluid is introduced at, Pa, relative to the lattice reference density;
    stress-controlled platens carry it on top of the effective confining stress."""
    bvalue_max_time: float = 2e-4
    """Simulated-time cap of one B-value test, s (the test stops earlier when steady)."""
    control_steps: int = 20
    """DEM steps between two platen-control updates in coupled runs (LIGGGHTS re-initialises
    when a platen velocity changes, so updating every LBM step would be costly)."""
    platen_fluid_stress: str = "pore_pressure"
    """How the fluid's normal stress on a platen is measured: ``pore_pressure`` (the pressure
    of the cells next to the platen weighted by their fluid fraction,
    :meth:`lbm.solver.FluidSolver.platen_pore_pressures_si`) or ``momentum_exchange`` (the
    bounce-back momentum of every cell next to it, the lattice fluid inside touching
    particles included; biased in a sheared packing, docs/status.md)."""

    loading_ramp_crossings: float = 2.0
    """The axial platens of the undrained test reach V_N over this many acoustic crossing
    times of the specimen's width (``W / c_s``), linearly, instead of at once; 0 starts them
    at V_N, as the paper states. At once, the pore fluid answers with a pressure wave of
    ``rho_f c_s V_N`` (demo specimen, I = 1e-3: the side platens' total stress fell to 28.5
    Pa of 50 during the first 40 LBM steps; over 2 crossings, to 46.9). The strain lost is
    ``V_N * ramp / H``, 3e-5 there."""
    remap_distance: float = 0.0
    """Distance, in cells, a particle centre may move from where the spheres were last
    mapped onto the lattice before they are mapped again (:class:`lbm.solids.MappingReuse`);
    in [0, 0.5) (``lbm.solids.MAX_REMAP_DISTANCE``). 0 maps them at every LBM step, as the
    paper does. Mapping is a third of an LBM step of the paper's lattice. Measured effect on
    the undrained demo: ``docs/lbm.md``, Re-mapping."""

    def __post_init__(self):
        s = "coupling"
        if not 0.0 <= self.remap_distance < MAX_REMAP_DISTANCE:
            _fail(s, "remap_distance", self.remap_distance,
                  f"must be in [0, {MAX_REMAP_DISTANCE}) cells")
        if self.platen_fluid_stress not in PLATEN_FLUID_STRESS:
            _fail(s, "platen_fluid_stress", self.platen_fluid_stress,
                  f"must be one of {', '.join(PLATEN_FLUID_STRESS)}")
        if not self.bvalue_compressibilities:
            _fail(s, "bvalue_compressibilities", [], "must list at least one value")
        for value in self.bvalue_compressibilities:
            if not value > 0:
                _fail(
                    s,
                    "bvalue_compressibilities",
                    list(self.bvalue_compressibilities),
                    "every compressibility must be positive",
                )
        _positive(s, self, "bvalue_stress_increment_rel", "mach_limit", "bvalue_max_time")
        if self.mach_limit > 1.0:
            _fail(s, "mach_limit", self.mach_limit,
                  "must not exceed 1 (the lattice's speed of sound; 0.1-0.3 is usual)")
        if self.control_steps < 1:
            _fail(s, "control_steps", self.control_steps, "must be a positive integer")
        if not (self.loading_ramp_crossings >= 0.0 and math.isfinite(self.loading_ramp_crossings)):
            _fail(s, "loading_ramp_crossings", self.loading_ramp_crossings,
                  "must be 0 (start at V_N) or a positive finite number")
        if self.checkpoint_interval < 1:
            _fail(s, "checkpoint_interval", self.checkpoint_interval, "must be positive")


@dataclass(frozen=True)
class Config:
    """Everything one run needs; build it with :func:`load_config`."""

    run: RunConfig = field(default_factory=RunConfig)
    specimen: SpecimenConfig = field(default_factory=SpecimenConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    dem: DemConfig = field(default_factory=DemConfig)
    biaxial: BiaxialConfig = field(default_factory=BiaxialConfig)
    fluid: FluidConfig = field(default_factory=FluidConfig)
    coupling: CouplingConfig = field(default_factory=CouplingConfig)
    source: str = ""
    """Path of the TOML file this came from (empty when built in code)."""

    def __post_init__(self):
        # The slab must be a whole number of lattice cells thick, since the lattice is
        # periodic in z with the specimen: thickness_factor is rounded up to that.
        s, dx = self.specimen, self.fluid.dx
        cells = math.ceil(s.thickness_factor * s.max_diameter / dx * (1.0 - 1e-9))
        object.__setattr__(self, "specimen", dataclasses.replace(
            s, thickness_factor=cells * dx / s.max_diameter))
        if self.material.friction < self.specimen.consolidation_friction:
            _fail(
                "specimen",
                "consolidation_friction",
                self.specimen.consolidation_friction,
                f"must not exceed [material] friction = {self.material.friction}",
            )
        overlap = expected_overlap(self)
        if overlap > MAX_EXPECTED_OVERLAP:
            _fail("specimen", "confining_stress", self.specimen.confining_stress,
                  f"would press the contacts into each other by about {overlap:.2g} of a "
                  f"diameter (sigma_c L_z / K^n with [material] normal_stiffness = "
                  f"{self.material.normal_stiffness:g} N/m; at most {MAX_EXPECTED_OVERLAP} "
                  "for rigid grains): lower it (Pa, not kPa) or raise normal_stiffness")
        if self.dem.timestep is not None:
            limit = critical_timestep(self) / math.pi
            if self.dem.timestep > limit:
                _fail(
                    "dem",
                    "timestep",
                    self.dem.timestep,
                    f"exceeds the stability limit T_min/pi = {limit:.3e} s "
                    "(Eqs. 25-26); lower it or remove it to use safety_factor",
                )

    @property
    def timestep(self) -> float:
        """DEM time step, s: the override or ``safety_factor * T_min`` (Eq. 26)."""
        if self.dem.timestep is not None:
            return self.dem.timestep
        return self.dem.safety_factor * critical_timestep(self)


MAX_EXPECTED_OVERLAP = 0.1
"""Largest mean contact overlap, as a fraction of the diameter, that a configuration may
ask for (:func:`expected_overlap`); beyond it the grains are no longer nearly rigid."""


def expected_overlap(config: Config) -> float:
    """Mean overlap of the loaded contacts over the diameter at the confining stress, about
    ``sigma_c L_z / K^n``: a column of discs of diameter d in a slab L_z thick carries
    sigma_c d L_z per contact (7e-3 measured at Table 1's 50 Pa, this estimate 5.5e-3)."""
    s = config.specimen
    return s.confining_stress * s.thickness / config.material.normal_stiffness


def contact_material(config: Config, friction: float | None = None) -> ContactMaterial:
    """The :class:`coupler.materials.ContactMaterial` of this configuration.

    ``friction`` replaces the contact friction (and switches rolling resistance off when 0),
    e.g. for frictionless consolidation; 0 also zeroes the rolling friction.
    """
    m = config.material
    mat = materials.material(
        m.model,
        normal_stiffness=m.normal_stiffness,
        shear_stiffness=m.shear_stiffness,
        restitution=m.restitution,
        friction=m.friction,
        rolling_model=m.rolling_model,
        rolling_friction=m.rolling_friction,
        density=config.specimen.density,
    )
    if friction is None:
        return mat
    rolling = mat.rolling_friction if friction > 0 else 0.0
    return mat.with_changes(friction=friction, rolling_friction=rolling)


def critical_timestep(config: Config) -> float:
    """T_min = 2 pi / omega_max, omega_max = sqrt(max k / min m), Eqs. (25)-(26), in s."""
    return contact_material(config).critical_period(config.specimen.min_diameter)


_SECTIONS = {f.name: f.type for f in dataclasses.fields(Config) if f.name != "source"}


def _coerce(section: str, key: str, value, hint):
    """Check a TOML value against a field's type hint; return it in the field's type."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return _coerce(section, key, value, args[0])
    if origin is tuple:
        if not isinstance(value, list):
            _fail(section, key, value, "must be a list")
        return tuple(_coerce(section, key, v, typing.get_args(hint)[0]) for v in value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(section, key, value, "must be a number")
        if not math.isfinite(value):     # nan and inf pass every "x < limit" check after
            _fail(section, key, value, "must be a finite number")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(section, key, value, "must be an integer")
        return value
    if hint is str and not isinstance(value, str):
        _fail(section, key, value, "must be a string")
    return value


def _build_section(name: str, table: dict):
    cls = globals()[_SECTIONS[name]] if isinstance(_SECTIONS[name], str) else _SECTIONS[name]
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in table.items():
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {known}"
            _fail(name, key, value, "unknown key" + hint)
        kwargs[key] = _coerce(name, key, value, hints[key])
    return cls(**kwargs)


def config_from_dict(data: dict, source: str = "") -> Config:
    """Build a validated :class:`Config` from a TOML-shaped dict (sections of keys)."""
    sections = {}
    for name, table in data.items():
        if name not in _SECTIONS:
            close = difflib.get_close_matches(name, list(_SECTIONS), n=1)
            raise ConfigError(
                f"[{name}]: unknown section"
                + (
                    f"; did you mean [{close[0]}]?"
                    if close
                    else f"; known sections: {list(_SECTIONS)}"
                )
            )
        if not isinstance(table, dict):
            raise ConfigError(f"[{name}]: must be a table of keys")
        sections[name] = _build_section(name, table)
    return Config(**sections, source=source)


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML run configuration (SI units)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err
    except (IsADirectoryError, PermissionError) as err:   # not found: the caller's message
        raise ConfigError(f"{path}: cannot be read as a configuration file "
                          f"({err.strerror})") from err
    return config_from_dict(data, source=str(path))


def write_config(config: Config, path: str | Path) -> Path:
    """Write ``config`` as a TOML file that :func:`load_config` reads back to the same values
    (JSON spells the strings, numbers, booleans and lists of these tables as TOML does).
    Used to run a modified config through the command line (tests, benchmarks)."""
    lines = []
    for name, table in dataclasses.asdict(config).items():
        if not isinstance(table, dict):
            continue
        lines.append(f"[{name}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in table.items()
                  if value is not None]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
