"""The instability check (lbm.diagnostics) watches the fluid cells, all of them and only them:
the fluid rectangle with the platens' perimeter cells, in both storage schemes."""

import numpy as np
import pytest

from lbm.diagnostics import LatticeInstability, speed_limit_u2
from lbm.fields import moments, set_equilibrium
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter

DX = 1e-6
UNITS = UnitConverter.from_tau(dx=DX, nu=1e-6, rho=1000.0, tau=0.8)
SHAPE = (12, 10, 4)
#: platens (cell-centre coordinates): fluid rectangle x 3..8, y 2..7
PLATENS_LU = np.array([2.4, 8.6, 1.4, 7.6])
#: a fluid cell next to the x-min platen, (z, y, x)
PERIMETER = (1, 4, 3)


def _solver(scheme, speeds_lu=(0.0, 0.0, 0.0, 0.0), sphere=False, precision="fp64"):
    """Fluid at rest between four platens moving at ``speeds_lu``, optionally a sphere."""
    s = FluidSolver(SHAPE, UNITS, walls=True, scheme=scheme, precision=precision)
    s.set_equilibrium(1.0, np.zeros(3))
    s.set_platens(PlatenState(position=(PLATENS_LU + 0.5) * DX,
                              velocity=UNITS.velocity_to_si(np.array(speeds_lu))))
    if sphere:
        s.set_particles(np.array([[6.0, 5.0, 2.0]]) * DX, UNITS.velocity_to_si(
            np.array([[0.01, -0.005, 0.0]])), np.zeros((1, 3)), np.array([2.2 * DX]))
    return s


def _with_populations(s, change):
    """Load into ``s`` its own state with the populations ``f`` changed by ``change(f)``."""
    d = s.state()
    change(d["f"])
    s.load_state(d)


@pytest.mark.parametrize("fill", ["nan", "fast"])
@pytest.mark.parametrize("scheme", ["pull", "aa"])
def test_cells_inside_the_platens_neither_trip_the_check_nor_change_the_fluid(scheme, fill):
    """Every cell inside the platens holds NaN, or a dense fluid at Mach 0.69 (the pull kernel
    keeps colliding them): three steps do not raise, and the fluid cells' populations are bit
    for bit those of a clean run (the cells are decoupled). A fourth step with a limit of
    Mach 1e-9, which the moving fluid cells exceed, counts the same cells in both."""
    clean, dirty = (_solver(scheme, (0.01, -0.01, 0.005, 0.0), sphere=True) for _ in range(2))
    behind = np.ones(SHAPE[::-1], bool)
    behind[clean.fluid_cells()] = False

    def corrupt(f):
        if fill == "nan":
            f[:, behind] = np.nan
        else:
            g = np.empty_like(f)
            set_equilibrium(g, np.full(SHAPE[::-1], 2.0),
                            np.broadcast_to([0.4, 0.0, 0.0], SHAPE[::-1] + (3,)).copy())
            f[:, behind] = g[:, behind]

    _with_populations(dirty, corrupt)
    for _ in range(3):
        clean.step(1)
        dirty.step(1)
        fluid = (slice(None),) + clean.fluid_cells()
        np.testing.assert_array_equal(dirty._populations()[fluid], clean._populations()[fluid])
    for s in (clean, dirty):
        s.mach_limit = 1e-9
        with pytest.raises(LatticeInstability, match="Mach number above the limit 1e-09"):
            s.step(1)
    np.testing.assert_array_equal(dirty._stats, clean._stats)
    assert clean._stats.sum() > 0


@pytest.mark.parametrize("cause", ["NaN", "Mach"])
@pytest.mark.parametrize("scheme", ["pull", "aa"])
def test_a_perimeter_cell_that_goes_unstable_is_caught_in_that_step_and_named(scheme, cause):
    """The outgoing population towards the x-min platen (``e = -x``) of a cell next to it is
    NaN, or 0.5 (bounced back, it gives the cell u_x = 0.5 / 1.5: Mach 0.577); only the wall
    pass reads it, so only the perimeter statistics can see it: step 1 raises, naming the
    cell."""
    s = _solver(scheme)
    z, y, x = PERIMETER

    def corrupt(f):
        f[2, z, y, x] = np.nan if cause == "NaN" else 0.5

    _with_populations(s, corrupt)
    message = (r"NaN/inf in the populations \(1 cell failed the check\)" if cause == "NaN"
               else r"Mach number above the limit 0\.3 in 1 cell \(the fastest after the "
                    r"step: 0\.577\)")
    with pytest.raises(LatticeInstability,
                       match=rf"^step 1: {message} at cell \(z, y, x\)=\(1, 4, 3\);"):
        s.step(1)


@pytest.mark.parametrize("scheme", ["pull", "aa"])
def test_an_infinite_density_is_caught_in_that_step(scheme):
    """A cell's rest population is +inf: its density is +inf, its velocity finite (the rest
    population carries no momentum), so only the density's finiteness can catch it; step 1
    raises, naming that cell (the rest population does not stream, so no other cell has
    seen it yet)."""
    s = _solver(scheme)

    def corrupt(f):
        f[0, 1, 4, 5] = np.inf

    _with_populations(s, corrupt)
    with pytest.raises(LatticeInstability, match=r"^step 1: NaN/inf in the populations \(1 cell "
                                                 r"failed the check\) at cell \(z, y, x\)="
                                                 r"\(1, 4, 5\);"):
        s.step(1)


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
@pytest.mark.parametrize("scheme", ["pull", "aa"])
def test_the_check_counts_every_fluid_cell_over_the_limit(scheme, precision):
    """Without particles the collision keeps rho and u, so the unstable cells a step counts
    (from the pre-collision moments) are, per plane, the fluid cells over the speed limit in
    the populations after it. With a limit of Mach 1e-9 only the cells the moving platens
    have set in motion count (the fluid at rest has u = 0 exactly): after one step the cells
    next to the platens, perimeter cells, then more with each step (all 144 by the fourth).
    Each step raises, and the counts are exact."""
    s = _solver(scheme, (0.02, -0.01, 0.0, 0.015), precision=precision)
    s.mach_limit = 1e-9
    fluid = np.prod([len(range(*c.indices(n))) for c, n in
                     zip(s.fluid_cells(), SHAPE[::-1], strict=True)])
    moving = []
    for _ in range(4):
        with pytest.raises(LatticeInstability, match="Mach number above the limit 1e-09"):
            s.step(1)
        rho, u = moments(s._populations(), np.zeros(3))
        cells = s.fluid_cells()
        over = (u[cells] ** 2).sum(axis=-1) > speed_limit_u2(s.mach_limit)
        np.testing.assert_array_equal(s._stats, (over | (rho[cells] <= 0.0)).sum(axis=(1, 2)))
        moving.append(s._stats.sum())
    assert 0 < moving[0] < fluid and moving[0] < moving[-1]


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_both_schemes_count_the_same_cells_around_a_moving_sphere(precision):
    """The in-place kernel counts in its cell loops, the pull kernel from its row buffer
    (``tests/lbm/test_collision.py`` checks that one against the equations). Around a moving
    sphere (PSM cells), with a limit of Mach 1e-9, both count the same cells in each of four
    steps: the disturbance spreads a cell per step, and the fluid it has not reached is at
    rest exactly, so no cell lies within the schemes' round-off (1e-16) of the limit."""
    counts = {}
    for scheme in ("pull", "aa"):
        s = _solver(scheme, sphere=True, precision=precision)
        s.mach_limit = 1e-9
        counts[scheme] = []
        for _ in range(4):
            with pytest.raises(LatticeInstability, match="Mach number above the limit"):
                s.step(1)
            counts[scheme].append(s._stats.copy())
    np.testing.assert_array_equal(counts["pull"], counts["aa"])
    assert 0 < counts["aa"][0].sum() < counts["aa"][-1].sum()
