"""The paper's contact law (Section 2.1, Eqs. 3-8, Table 1) as LIGGGHTS 3.8 material models.

The paper (Johnson et al.) uses a linear normal spring K^n with hysteretic
unloading at E_r K^n (Walton-Braun, Eq. 6), a Coulomb-limited tangential spring
K^s (Eq. 7), a rolling spring K^m limited at f^n tan(phi_m) (Eq. 8) and
frictionless rigid walls.  LIGGGHTS 3.8 has no single model with all of these,
so two named models are offered:

``hysteretic`` (default) -- ``edinburgh/stiffness``
    Eq. (6) exactly: loading at K^n, unloading at E_r K^n, so e = sqrt(1/E_r)
    for every pair and every impact velocity (Walton & Braun 1986).  But the
    model sets the tangential stiffness equal to K^n: K^s = 1.43e-2 N/m, five
    times Table 1's 2.86e-3 N/m.
``linear`` -- ``hooke/stiffness``
    K^n and K^s exactly as Table 1, but energy is lost through a viscous
    normal dashpot.  Its damping is set so that a reference pair (two spheres
    of ``reference_diameter``) rebounds with ``restitution``; since the
    damping ratio grows with sqrt(m_eff), smaller pairs rebound more and larger
    pairs less (for e = 0.1 and 0.71-1.42 um grains: from about 0.3 down to
    overdamped).  The normal force can turn slightly attractive at the end of a
    contact (``limitForce`` off, which keeps e exact).

Cost: this build has an optimised (whitelisted) kernel for the ``linear`` combination
but not for ``edinburgh/stiffness`` (LIGGGHTS warns: up to 20% slower DEM steps).

Why ``hysteretic`` is the default: dissipation is the paper's own mechanism,
independent of mass, size and velocity, which matters in a polydisperse
quasi-static specimen where the linear model's e varies from 0.3 to 0 across
Table 1's size range; the cost is a shear stiffness 5x the paper's.

Rolling resistance (Eq. 8) uses LIGGGHTS' ``epsd2`` (Iwashita-Oda): a rolling
spring on the relative rotation, capped at mu_r R* |F_n|, with no dashpot --
the closest form to Eq. (8).  Mapping: K^m = k_t R*^2 (k_t = K^s for
``linear``, K^n for ``hysteretic``; R* = R_A R_B / (R_A + R_B)); Eq. (8)'s
tan(phi_m), which must carry a length to bound a moment, is mu_r R*.  The paper
gives no value for K^m or phi_m: ``rolling_friction = 0.1`` is this project's
choice.  ``epsd3`` (rolling stiffness set through a coefficient, with a
dashpot switched off here) and ``cdt`` (constant torque, no spring) are
offered too.

Walls get their own atom type (``wall_type``, default 2) with friction 0 and no
rolling resistance, so particle-wall forces are purely normal.

Density: the paper gives none; 2650 kg/m^3 (quartz) is the default.

All values SI.  ``ContactMaterial.commands()`` emits the LIGGGHTS input.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, fields, replace
from enum import Enum
from pathlib import Path


class ContactModel(str, Enum):
    """Normal/tangential law: ``hysteretic`` (edinburgh/stiffness), ``linear`` (hooke/stiffness)."""

    HYSTERETIC = "hysteretic"
    LINEAR = "linear"


class RollingModel(str, Enum):
    """LIGGGHTS rolling-resistance model (``off`` for none)."""

    EPSD2 = "epsd2"
    EPSD3 = "epsd3"
    CDT = "cdt"
    OFF = "off"


_PAIR_STYLE = {
    ContactModel.HYSTERETIC: "edinburgh/stiffness",
    ContactModel.LINEAR: "hooke/stiffness",
}
_SYMMETRIC_HISTORY = {
    ContactModel.HYSTERETIC: slice(0, 4),
    ContactModel.LINEAR: None,
}
"""Per-contact history values that are the same for both atoms of a pair (scalars) yet
registered as antisymmetric by LIGGGHTS 3.8 (``Liggghts.symmetrise_contact_history``):
``edinburgh/stiffness`` registers deltaMax, old_delta, kc and fo first (the default surface
model keeps none); ``hooke/stiffness`` keeps only the tangential spring, a vector."""


def sphere_mass(diameter: float, density: float) -> float:
    """Mass (kg) of a sphere: rho pi d^3 / 6."""
    return density * math.pi * diameter**3 / 6.0


def critical_period(max_stiffness: float, min_mass: float) -> float:
    """T_min = 2 pi / omega_max with omega_max = sqrt(max k / min m) (paper Eqs. 25-26), in s.

    The DEM step should be a small fraction of it (at least ~10 steps per contact).
    """
    if not (max_stiffness > 0 and min_mass > 0):
        raise ValueError(f"need positive stiffness and mass, got k={max_stiffness}, m={min_mass}")
    return 2.0 * math.pi / math.sqrt(max_stiffness / min_mass)


def _positive(name: str, value: float, fix: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(
            f"ContactMaterial.{name} must be a positive finite number, got {value!r}; {fix}"
        )


def _nonnegative(name: str, value: float, fix: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(
            f"ContactMaterial.{name} must be a finite number >= 0, got {value!r}; {fix}"
        )


@dataclass(frozen=True)
class ContactMaterial:
    """One material (particles + frictionless walls) for LIGGGHTS, SI units."""

    model: ContactModel = ContactModel.HYSTERETIC
    """``hysteretic`` (edinburgh/stiffness, the default) or ``linear`` (hooke/stiffness)."""
    normal_stiffness: float = 1.43e-2
    """K^n (N/m), loading stiffness (Table 1)."""
    shear_stiffness: float = 2.86e-3
    """K^s (N/m), Table 1.  Used by ``linear`` only; ``hysteretic`` uses K^n (tied by LIGGGHTS)."""
    restitution: float = 0.1
    """Coefficient of restitution (Table 1).  ``hysteretic``: E_r = 1/e^2 (Eq. 6);
    ``linear``: viscous damping giving e for the reference pair."""
    friction: float = 0.5
    """Particle-particle contact friction tan(phi) (Eq. 7, Table 1)."""
    rolling_model: RollingModel = RollingModel.EPSD2
    """Rolling resistance model (Eq. 8); ``epsd2`` is closest (spring + cap, no dashpot)."""
    rolling_friction: float = 0.1
    """mu_r: rolling moment cap mu_r R* |F_n|, so Eq. (8)'s tan(phi_m) = mu_r R* (own choice)."""
    rolling_stiffness_coefficient: float = 2.25
    """``epsd3`` only: K^m = c K^n mu_r^2 R*^2 (Ai et al. 2011 use 2.25)."""
    wall_friction: float = 0.0
    """Particle-wall friction; the paper's walls are frictionless."""
    density: float = 2650.0
    """Particle density (kg/m^3); not in the paper, quartz assumed."""
    reference_diameter: float = 1.0e-6
    """``linear`` only: diameter (m) of the equal pair whose restitution is exactly ``restitution``
    (1 um ~ geometric mean of Table 1's 0.71-1.42 um)."""
    particle_type: int = 1
    """LIGGGHTS atom type of the particles."""
    wall_type: int = 2
    """LIGGGHTS atom type of the walls (their own type so wall friction can be 0)."""

    def __post_init__(self):
        try:
            object.__setattr__(self, "model", ContactModel(self.model))
        except ValueError:
            raise ValueError(
                f"ContactMaterial.model must be one of {[m.value for m in ContactModel]}, "
                f"got {self.model!r}"
            ) from None
        try:
            object.__setattr__(self, "rolling_model", RollingModel(self.rolling_model))
        except ValueError:
            raise ValueError(
                f"ContactMaterial.rolling_model must be one of "
                f"{[m.value for m in RollingModel]}, got {self.rolling_model!r}"
            ) from None
        _positive("normal_stiffness", self.normal_stiffness, "Table 1 has 1.43e-2 N/m")
        _positive("shear_stiffness", self.shear_stiffness, "Table 1 has 2.86e-3 N/m")
        _positive("density", self.density, "use 2650 kg/m^3 for quartz")
        _positive(
            "reference_diameter",
            self.reference_diameter,
            "use a typical grain diameter in m, e.g. 1e-6",
        )
        _positive(
            "rolling_stiffness_coefficient",
            self.rolling_stiffness_coefficient,
            "Ai et al. use 2.25",
        )
        _nonnegative("friction", self.friction, "Table 1 has 0.5")
        _nonnegative("wall_friction", self.wall_friction, "the paper's walls are frictionless (0)")
        _nonnegative("rolling_friction", self.rolling_friction, "use 0 with rolling_model='off'")
        if not (isinstance(self.restitution, (int, float)) and 0 < self.restitution < 1):
            raise ValueError(
                f"ContactMaterial.restitution must be in (0, 1), got {self.restitution!r}; "
                "Table 1 has 0.1 (an elastic contact, e = 1, is not a hysteretic model)"
            )
        if self.rolling_model == RollingModel.EPSD3 and self.rolling_friction == 0:
            raise ValueError(
                "ContactMaterial.rolling_friction must be > 0 with rolling_model='epsd3' "
                "(its stiffness is proportional to mu_r^2); or use rolling_model='off'"
            )
        if self.rolling_model == RollingModel.EPSD3 and self.rolling_stiffness_coefficient < 1:
            raise ValueError(
                "ContactMaterial.rolling_stiffness_coefficient must be >= 1 with "
                "rolling_model='epsd3' (LIGGGHTS' sanity check for SI units); Ai et al. use 2.25"
            )
        for name in ("particle_type", "wall_type"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"ContactMaterial.{name} must be an integer >= 1, got {value!r}")
        if self.particle_type == self.wall_type:
            raise ValueError(
                "ContactMaterial.wall_type must differ from particle_type "
                "(walls need their own type to be frictionless)"
            )

    # ----------------------------------------------------------------- derived quantities

    @property
    def unloading_ratio(self) -> float:
        """E_r = k_unload / k_load = 1 / e^2 (Walton-Braun, Eq. 6); 1 for ``linear``."""
        if self.model != ContactModel.HYSTERETIC:
            return 1.0
        return float(f"{1.0 / self.restitution**2:.12g}")  # 100, not 99.99999999999999

    @property
    def effective_shear_stiffness(self) -> float:
        """K^s (N/m) the LIGGGHTS model actually uses (K^n for ``hysteretic``)."""
        return (
            self.normal_stiffness if self.model == ContactModel.HYSTERETIC else self.shear_stiffness
        )

    @property
    def symmetric_history(self) -> slice | None:
        """Columns of the pair contact history LIGGGHTS mis-signs on the second atom of a pair
        (``_SYMMETRIC_HISTORY``), or None."""
        return _SYMMETRIC_HISTORY[self.model]

    @property
    def max_stiffness(self) -> float:
        """Stiffest spring (N/m) for Eq. (25).

        E_r K^n for ``hysteretic`` (the unloading branch), else max(K^n, K^s).
        """
        return max(self.normal_stiffness * self.unloading_ratio, self.effective_shear_stiffness)

    def mass(self, diameter: float) -> float:
        """Particle mass (kg) of a sphere of ``diameter`` (m)."""
        return sphere_mass(diameter, self.density)

    @property
    def reference_effective_mass(self) -> float:
        """m_eff (kg) of two equal spheres of ``reference_diameter``."""
        return 0.5 * self.mass(self.reference_diameter)

    @property
    def normal_damping(self) -> float:
        """``linear``: gamma_n (1/s) of hooke/stiffness (force gamma_n m_eff v_n); else 0.

        Exact e for the reference pair: gamma_n = 2 (-ln e) omega_0 / sqrt(pi^2 + ln^2 e),
        omega_0 = sqrt(K^n / m_eff,ref).
        """
        if self.model == ContactModel.HYSTERETIC:
            return 0.0
        ln_e = math.log(self.restitution)
        omega0 = math.sqrt(self.normal_stiffness / self.reference_effective_mass)
        return 2.0 * (-ln_e) * omega0 / math.sqrt(math.pi**2 + ln_e**2)

    def restitution_for(self, effective_mass: float) -> float:
        """Coefficient of restitution of a head-on contact with m_eff (kg) in this model."""
        if self.model == ContactModel.HYSTERETIC:
            return self.restitution
        beta = 0.5 * self.normal_damping
        w0sq = self.normal_stiffness / effective_mass
        if beta**2 >= w0sq:
            return 0.0
        return math.exp(-math.pi * beta / math.sqrt(w0sq - beta**2))

    def contact_duration(self, effective_mass: float) -> float:
        """Duration (s) of a head-on contact with m_eff (kg) in this model.

        ``hysteretic``: a quarter period loading at K^n plus a quarter period unloading at
        E_r K^n; ``linear``: pi / omega_d of the damped oscillator (inf if overdamped).
        The undamped linear contact lasts pi sqrt(m_eff / K^n).
        """
        k = self.normal_stiffness
        if self.model == ContactModel.HYSTERETIC:
            return (
                0.5
                * math.pi
                * math.sqrt(effective_mass / k)
                * (1.0 + 1.0 / math.sqrt(self.unloading_ratio))
            )
        beta = 0.5 * self.normal_damping
        if beta**2 >= k / effective_mass:
            return math.inf  # overdamped: the spheres never separate
        return math.pi / math.sqrt(k / effective_mass - beta**2)

    def rolling_stiffness(self, effective_radius: float) -> float:
        """K^m (N m/rad) of the rolling spring for R* (m) (Eq. 8 mapping); 0 without a spring."""
        if self.rolling_model == RollingModel.EPSD2:
            return self.effective_shear_stiffness * effective_radius**2
        if self.rolling_model == RollingModel.EPSD3:
            return (
                self.rolling_stiffness_coefficient
                * self.normal_stiffness
                * self.rolling_friction**2
                * effective_radius**2
            )
        return 0.0

    def rolling_moment_limit(self, normal_force: float, effective_radius: float) -> float:
        """Cap (N m) of the rolling moment: mu_r R* |F_n| (Eq. 8 with tan(phi_m) = mu_r R*)."""
        if self.rolling_model == RollingModel.OFF:
            return 0.0
        return self.rolling_friction * effective_radius * abs(normal_force)

    def critical_period(self, min_diameter: float) -> float:
        """T_min (s) of Eqs. (25)-(26) for the smallest particle of ``min_diameter`` (m)."""
        return critical_period(self.max_stiffness, self.mass(min_diameter))

    # ----------------------------------------------------------------- LIGGGHTS input

    @property
    def ntypes(self) -> int:
        """Number of atom types the property tables cover."""
        return max(self.particle_type, self.wall_type)

    def _table(self, particle: float, wall: float) -> str:
        """peratomtypepair values: ``particle`` between particles, ``wall`` with a wall."""
        n = self.ntypes
        vals = []
        for i in range(1, n + 1):
            for j in range(1, n + 1):
                vals.append(particle if (i == j == self.particle_type) else wall)
        return f"peratomtypepair {n} " + " ".join(repr(float(v)) for v in vals)

    def _model_args(self, rolling: bool) -> str:
        parts = [f"model {_PAIR_STYLE[self.model]}", "tangential history"]
        if rolling and self.rolling_model != RollingModel.OFF:
            parts.append(f"rolling_friction {self.rolling_model.value}")
        return " ".join(parts)

    def model_keywords(self) -> str:
        """Model keyword/value pairs (after the models in ``pair_style``, after the wall args in
        ``fix wall/gran``): no tangential dashpot; ``linear``: relative damping, no force limit."""
        kws = "tangential_damping off"
        if self.model == ContactModel.LINEAR:
            kws += " absolute_damping off limitForce off"
        return kws

    def pair_style(self) -> str:
        """The ``pair_style gran ...`` command."""
        return f"pair_style gran {self._model_args(rolling=True)} {self.model_keywords()}"

    def wall_model(self) -> str:
        """Model types for ``fix wall/gran`` (no rolling resistance: walls are frictionless).

        Use as ``fix ID all wall/gran {wall_model()} mesh n_meshes 1 meshes M {model_keywords()}``.
        """
        return self._model_args(rolling=False)

    def property_commands(self) -> list[str]:
        """The ``fix property/global`` commands the models need (ids ``mat_*``)."""
        kn = self.normal_stiffness
        cmds = []

        def prop(name, particle, wall):
            cmds.append(f"fix mat_{name} all property/global {name} {self._table(particle, wall)}")

        if self.model == ContactModel.HYSTERETIC:
            prop("LoadingStiffness", kn, kn)
            prop("UnloadingStiffness", self.unloading_ratio, self.unloading_ratio)
            prop("coefficientAdhesionStiffness", 0.0, 0.0)
            prop("pullOffForce", 0.0, 0.0)
            prop("surfaceEnergy", 0.0, 0.0)
            # viscous part of edinburgh/stiffness off: restitution 1 -> gamma = 0
            prop("coefficientRestitution", 1.0, 1.0)
            cmds.append("fix mat_overlapExponent all property/global overlapExponent scalar 1.0")
            cmds.append("fix mat_adhesionExponent all property/global adhesionExponent scalar 1.0")
        else:
            prop("kn", kn, kn)
            prop("kt", self.shear_stiffness, self.shear_stiffness)
            prop("gamman", self.normal_damping, self._wall_damping())
            prop("gammat", 0.0, 0.0)
        prop("coefficientFriction", self.friction, self.wall_friction)
        if self.rolling_model != RollingModel.OFF:
            prop("coefficientRollingFriction", self.rolling_friction, 0.0)
        if self.rolling_model == RollingModel.EPSD3:
            prop("coefficientRollingViscousDamping", 0.0, 0.0)
            cmds.append(
                # the manual says coeffRollingStiffness; this build reads rollingStiffness (>= 1)
                "fix mat_rollingStiffness all property/global rollingStiffness "
                f"scalar {self.rolling_stiffness_coefficient!r}"
            )
        return cmds

    def _wall_damping(self) -> float:
        """``linear``: gamma_n for particle-wall pairs, giving e for a reference particle on a wall
        (m_eff = m, the wall being infinitely heavy)."""
        ln_e = math.log(self.restitution)
        omega0 = math.sqrt(self.normal_stiffness / self.mass(self.reference_diameter))
        return 2.0 * (-ln_e) * omega0 / math.sqrt(math.pi**2 + ln_e**2)

    def commands(self) -> list[str]:
        """All material commands: ``pair_style``, ``pair_coeff * *`` and the properties.

        Send them after ``create_box`` with at least ``ntypes`` atom types.
        """
        return [self.pair_style(), "pair_coeff * *", *self.property_commands()]

    def with_changes(self, **changes) -> ContactMaterial:
        """A copy with some fields changed (validated again); unknown names are rejected."""
        names = {f.name for f in fields(self)}
        for key in changes:
            if key not in names:
                hint = difflib.get_close_matches(key, names, n=1)
                raise TypeError(
                    f"ContactMaterial has no field {key!r}"
                    + (f"; perhaps you meant {hint[0]!r}" if hint else "")
                )
        return replace(self, **changes)


MATERIALS: dict[str, ContactMaterial] = {
    "hysteretic": ContactMaterial(model=ContactModel.HYSTERETIC),
    "linear": ContactMaterial(model=ContactModel.LINEAR),
}
"""The two named material models with the paper's Table 1 values."""

DEFAULT_MATERIAL = "hysteretic"


def material(name: str = DEFAULT_MATERIAL, **changes) -> ContactMaterial:
    """A named material model (``hysteretic`` or ``linear``), optionally with fields changed."""
    if name not in MATERIALS:
        hint = difflib.get_close_matches(name, MATERIALS, n=1)
        raise ValueError(
            f"unknown material model {name!r}; choose one of {sorted(MATERIALS)}"
            + (f" (perhaps you meant {hint[0]!r})" if hint else "")
        )
    return MATERIALS[name].with_changes(**changes) if changes else MATERIALS[name]


def input_template(name: str) -> str:
    """The material commands of model ``name`` as a LIGGGHTS input file (for running the
    ``liggghts`` executable by hand; ``liggghts_inputs/materials_<name>.in``)."""
    mat = material(name)
    head = [
        f"# LIGGGHTS 3.8 material commands of coupler.materials.material({name!r}),",
        "# written by coupler.materials.write_input_template; tests check it is current.",
        "# Particles are atom type 1, walls type 2 (frictionless). Include after create_box 2.",
        f"# Mesh walls: fix ID all wall/gran {mat.wall_model()} mesh n_meshes K meshes ... "
        f"{mat.model_keywords()}",
    ]
    return "\n".join(head + mat.commands()) + "\n"


def write_input_template(name: str, directory) -> Path:
    """Write :func:`input_template` of ``name`` to ``directory/materials_<name>.in``."""
    path = Path(directory) / f"materials_{name}.in"
    path.write_text(input_template(name))
    return path
