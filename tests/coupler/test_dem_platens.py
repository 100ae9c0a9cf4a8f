"""Platen control with real LIGGGHTS: a stress-controlled platen follows a target changed
while running, and an external (fluid) force is added to the particles' force."""

from __future__ import annotations

import pytest

from coupler.platens import NAMES
from coupler.prepare import equilibrate, load_specimen, open_dem_run


@pytest.fixture()
def dem_run(prepared):
    config, _ = prepared
    packing, restart, _ = load_specimen(config)
    run = open_dem_run(config, config.run.path / "platen_test.log", packing, restart=restart)
    run.set_damping(True)
    yield config, run
    run.close()


def test_stress_platens_follow_a_target_changed_while_running(dem_run):
    config, run = dem_run
    sigma = config.specimen.confining_stress
    run.platens.set_stress(NAMES, sigma)
    run.platens.advance(config.biaxial.control_steps)
    run.platens.set_stress(NAMES, 1.2 * sigma)
    row = equilibrate(run, "target +20 %")
    assert row["equilibrium"] == 1.0
    for name in NAMES:  # the equilibrium criterion: every platen within 1 %
        assert run.platens.stress(name) == pytest.approx(1.2 * sigma, rel=0.01)


def test_external_force_is_added_to_the_particle_force(dem_run):
    config, run = dem_run
    sigma = config.specimen.confining_stress
    platens = run.platens
    run.platens.set_stress(NAMES, sigma)
    # an external compressive force carrying half of the target on every platen (as a pore
    # fluid would): the particles must carry the other half
    half = {n: 0.5 * sigma * platens.contact_length(n) * platens.thickness for n in NAMES}
    platens.set_external_forces(half)
    equilibrate(run, "half external")
    for name in NAMES:
        assert platens.stress(name, include_external=True) == pytest.approx(sigma, rel=0.02)
        assert platens.stress(name) == pytest.approx(0.5 * sigma, rel=0.05)


def test_a_velocity_ramp_moves_the_platen_by_its_integral(dem_run):
    """V_N reached linearly over a ramp of 10 control intervals: each interval's speed is the
    ramp's value at its middle, so after the ramp and 5 more intervals at V_N LIGGGHTS has
    moved the platen by V_N (ramp / 2 + 5 intervals), the ramp's exact integral (1e-9
    relative: the positions are LIGGGHTS' own)."""
    config, run = dem_run
    platens = run.platens
    steps = config.biaxial.control_steps
    interval = steps * run.lmp.timestep
    v_n = 1e-4 * platens.height / interval       # 1e-4 of the height per interval
    start = platens.platens["top"].position
    platens.set_velocity(("top",), v_n, ramp_time=10 * interval)
    speeds = []
    for _ in range(15):
        platens.advance(steps)
        speeds.append(platens.platens["top"].speed)
    assert speeds[0] == pytest.approx(0.05 * v_n, rel=1e-12)
    assert speeds[9] == pytest.approx(0.95 * v_n, rel=1e-12)
    assert speeds[10:] == [v_n] * 5
    travel = start - platens.platens["top"].position
    assert travel == pytest.approx(v_n * (5 + 5) * interval, rel=1e-9)


def test_the_confining_pair_moves_as_one_and_needs_both_sides(dem_run):
    """Switched from two servos (whose integrals differ after loading) to the confining mode,
    the side pair shares one integral and one error, so both take the same speed at every
    control; one side taken out of the mode leaves the other alone, which is refused."""
    config, run = dem_run
    platens = run.platens
    sigma = config.specimen.confining_stress
    platens.set_stress(("left", "right"), 1.2 * sigma)
    for _ in range(3):
        platens.advance(config.biaxial.control_steps)
    left, right = platens.platens["left"], platens.platens["right"]
    assert left.integral != right.integral
    platens.set_stress(("left", "right"), sigma, mode="confining")
    assert left.integral == right.integral
    for _ in range(3):
        platens.advance(config.biaxial.control_steps)
        assert left.speed == right.speed
    platens.set_velocity(("left",), 0.0)
    with pytest.raises(RuntimeError, match="needs both side platens"):
        platens.advance(config.biaxial.control_steps)
    with pytest.raises(ValueError, match="side pair"):
        platens.set_stress(("left", "top"), sigma, mode="confining")
