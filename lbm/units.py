"""The single converter between SI and lattice units (paper Eqs. 14 and 19).

Lattice units: lengths in ``dx``, times in ``dt``, densities in the reference fluid
density ``rho`` (so the lattice reference density is 1), hence masses in ``rho dx^3``.
Every quantity that crosses between the lattice and SI goes through one
:class:`UnitConverter`; method names say the direction (``*_to_lu`` / ``*_to_si``).

Derived scales (SI)::

    c      = dx / dt                      lattice velocity
    cs     = c / sqrt(3)                  speed of sound
    nu     = (tau - 1/2) dx^2 / (3 dt)    Eq. (14)
    beta   = 1 / (rho cs^2) = 3 dt^2 / (rho dx^2)          Eq. (19)
    mass   = rho dx^3,   force = rho dx^4 / dt^2,   torque = rho dx^5 / dt^2
    stress = pressure = rho dx^2 / dt^2

Pressure: the lattice equation of state is ``p_lu = cs_lu^2 rho_lu`` with
``cs_lu^2 = 1/3``. Pressures are always *relative to the reference density*: a lattice
density ``rho_lu`` corresponds to ``p_si = (rho_lu - 1) / 3 * rho dx^2 / dt^2``
(:meth:`UnitConverter.density_lu_to_pressure_si`), and a lattice pressure difference
``dp_lu`` to ``dp_lu * rho dx^2 / dt^2`` (:meth:`pressure_to_si`).

Force: Eq. (23) gives momentum exchanged per time step in lattice units, i.e. a lattice
force; the paper's "multiply by dx^3/dt" omits the density and the per-step factor
``dx/dt``; the consistent SI factor is ``rho dx^4 / dt^2``.
"""

import math
from dataclasses import dataclass

from lbm.lattice import CS2


def _require_positive(name, value, fix):
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}; {fix}")


@dataclass(frozen=True)
class UnitConverter:
    """SI <-> lattice conversions for one lattice.

    Build with :meth:`from_tau` or :meth:`from_compressibility`; the constructor takes the
    three SI scales and the time step directly.

    Attributes
    ----------
    dx : float
        Lattice spacing, m.
    nu : float
        Kinematic viscosity, m^2/s.
    rho : float
        Reference fluid density, kg/m^3 (lattice density 1).
    dt : float
        Lattice time step, s.
    """

    dx: float
    nu: float
    rho: float
    dt: float

    def __post_init__(self):
        _require_positive("dx", self.dx, "give the lattice spacing in metres")
        _require_positive("nu", self.nu, "give the kinematic viscosity in m^2/s")
        _require_positive("rho", self.rho, "give the fluid density in kg/m^3")
        _require_positive("dt", self.dt, "give the time step in seconds")
        if not self.tau > 0.5:
            raise ValueError(f"dx={self.dx!r}, nu={self.nu!r}, dt={self.dt!r} give tau = "
                             f"{self.tau!r}, not above 0.5 (Eq. 14: the lattice viscosity "
                             "nu dt / dx^2 is too small); increase dt (or beta) or nu, or "
                             "decrease dx")

    @classmethod
    def from_tau(cls, dx, nu, rho, tau):
        """Converter with relaxation time ``tau``: ``dt = (tau - 1/2) dx^2 / (3 nu)`` (Eq. 14)."""
        if not tau > 0.5:
            raise ValueError(
                f"tau must be > 0.5 for a positive viscosity (Eq. 14), got tau={tau!r}; "
                "choose tau in about 0.55-3 (larger tau = larger dt and compressibility)")
        _require_positive("dx", dx, "give the lattice spacing in metres")
        _require_positive("nu", nu, "give the kinematic viscosity in m^2/s")
        return cls(dx=float(dx), nu=float(nu), rho=float(rho),
                   dt=(tau - 0.5) * dx * dx / (3.0 * nu))

    @classmethod
    def from_compressibility(cls, dx, nu, rho, beta):
        """Converter whose fluid compressibility is ``beta`` (1/Pa): ``dt = dx sqrt(beta rho / 3)``.

        From Eq. (19), ``beta = 3 dt^2 / (rho dx^2)``. Raises ValueError (from the
        constructor) if the resulting ``tau`` (Eq. 14) is not above 0.5.
        """
        _require_positive("beta", beta, "give the fluid compressibility in 1/Pa")
        _require_positive("rho", rho, "give the fluid density in kg/m^3")
        _require_positive("dx", dx, "give the lattice spacing in metres")
        return cls(dx=float(dx), nu=float(nu), rho=float(rho),
                   dt=dx * math.sqrt(beta * rho / 3.0))

    # ---- derived scales -------------------------------------------------------------------
    @property
    def tau(self):
        """Relaxation time, lattice units (Eq. 14)."""
        return 0.5 + 3.0 * self.nu * self.dt / (self.dx * self.dx)

    @property
    def nu_lu(self):
        """Kinematic viscosity in lattice units, ``(tau - 1/2)/3``."""
        return self.nu * self.dt / (self.dx * self.dx)

    @property
    def c(self):
        """Lattice velocity ``dx/dt``, m/s."""
        return self.dx / self.dt

    @property
    def cs(self):
        """Speed of sound ``c / sqrt(3)``, m/s."""
        return self.c * math.sqrt(CS2)

    @property
    def beta(self):
        """Fluid compressibility ``1/(rho cs^2)``, 1/Pa (Eq. 19)."""
        return 1.0 / (self.rho * self.cs**2)

    @property
    def mu(self):
        """Dynamic viscosity ``nu rho``, Pa s."""
        return self.nu * self.rho

    @property
    def _pressure_scale(self):
        return self.rho * self.c**2

    # ---- conversions ----------------------------------------------------------------------
    def length_to_lu(self, x_si):
        """m -> cells."""
        return x_si / self.dx

    def length_to_si(self, x_lu):
        """cells -> m."""
        return x_lu * self.dx

    def time_to_lu(self, t_si):
        """s -> steps."""
        return t_si / self.dt

    def time_to_si(self, t_lu):
        """steps -> s."""
        return t_lu * self.dt

    def velocity_to_lu(self, u_si):
        """m/s -> dx/dt."""
        return u_si * (self.dt / self.dx)

    def velocity_to_si(self, u_lu):
        """dx/dt -> m/s."""
        return u_lu * (self.dx / self.dt)

    def angular_velocity_to_lu(self, w_si):
        """rad/s -> rad/step."""
        return w_si * self.dt

    def angular_velocity_to_si(self, w_lu):
        """rad/step -> rad/s."""
        return w_lu / self.dt

    def density_to_lu(self, rho_si):
        """kg/m^3 -> lattice density (reference = 1)."""
        return rho_si / self.rho

    def density_to_si(self, rho_lu):
        """lattice density -> kg/m^3."""
        return rho_lu * self.rho

    def mass_to_lu(self, m_si):
        """kg -> rho dx^3."""
        return m_si / (self.rho * self.dx**3)

    def mass_to_si(self, m_lu):
        """rho dx^3 -> kg."""
        return m_lu * (self.rho * self.dx**3)

    def pressure_to_lu(self, p_si):
        """Pa -> lattice pressure (difference), ``p_si / (rho c^2)``."""
        return p_si / self._pressure_scale

    def pressure_to_si(self, p_lu):
        """lattice pressure (difference) -> Pa."""
        return p_lu * self._pressure_scale

    def density_lu_to_pressure_si(self, rho_lu):
        """Pressure relative to the reference, Pa: ``cs_lu^2 (rho_lu - 1) rho c^2``."""
        return self.pressure_to_si(CS2 * (rho_lu - 1.0))

    def pressure_si_to_density_lu(self, p_si):
        """Inverse of :meth:`density_lu_to_pressure_si`."""
        return 1.0 + self.pressure_to_lu(p_si) / CS2

    def stress_to_lu(self, s_si):
        """Pa -> lattice stress."""
        return s_si / self._pressure_scale

    def stress_to_si(self, s_lu):
        """lattice stress -> Pa."""
        return s_lu * self._pressure_scale

    def force_to_lu(self, f_si):
        """N -> lattice force (momentum per step), ``f / (rho dx^4 / dt^2)``."""
        return f_si / (self._pressure_scale * self.dx**2)

    def force_to_si(self, f_lu):
        """lattice force -> N, ``f_lu rho dx^4 / dt^2``."""
        return f_lu * (self._pressure_scale * self.dx**2)

    def torque_to_lu(self, t_si):
        """N m -> lattice torque."""
        return t_si / (self._pressure_scale * self.dx**3)

    def torque_to_si(self, t_lu):
        """lattice torque -> N m, ``t_lu rho dx^5 / dt^2``."""
        return t_lu * (self._pressure_scale * self.dx**3)
