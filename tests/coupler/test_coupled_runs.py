"""Coupled DEM-LBM runs with the real LIGGGHTS and lattice, on the 64-particle specimen of
``conftest.py`` (fixture ``prepared``).

Reduced sizes for CI: one compressibility for the B-value test and a few tenths of a
percent of axial strain for the undrained test; what is checked does not depend on size.
"""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from coupler.biaxial import sample_strains
from coupler.config import ConfigError, config_from_dict
from tests.coupler.conftest import copy_specimen

pytestmark = pytest.mark.slow


def coupled_config(base, **changes):
    """The prepared specimen's config with ``[fluid]``/``[coupling]``/``[biaxial]`` changes."""
    data = {
        "run": {"output_dir": base.run.output_dir, "seed": base.run.seed},
        "specimen": {"n_particles": base.specimen.n_particles},
        "fluid": {"compressibility": 2.4e-5},
        "coupling": {"bvalue_max_time": 5e-5, "checkpoint_interval": 100},
        "biaxial": {"axial_strain_final": 0.002, "snapshot_strains": [0.0],
                    "sample_strain": 5e-4, "inertial_number": 1e-2},
    }
    for name, table in changes.items():
        data[name] = {**data.get(name, {}), **table}
    return config_from_dict(data)


def test_a_bvalue_time_cap_shorter_than_one_window_is_refused_before_anything_runs(prepared):
    # one window is 4 acoustic crossings of the 64-particle specimen (489 LBM steps, 5.4 us); the
    # sweep stops at the first window's end past the cap, so a shorter cap measured nothing
    from coupler.bvalue import run_bvalue_sweep

    config = coupled_config(prepared[0], coupling={"bvalue_max_time": 1e-8})
    with pytest.raises(ConfigError, match=r"bvalue_max_time = 1e-08 s is shorter than one "
                                          r"window .* at beta = 2\.4e-05"):
        run_bvalue_sweep(config, [2.4e-5])


def test_bvalue_matches_skempton_with_the_lattice_fluid_fraction(prepared):
    """B within 5% of Skempton's B counting the fluid the lattice really holds.

    5% is the issue's target; measured here 0.793 against 0.785 (+1.0%; +1.5% before the
    moving-wall term's split, lbm.walls.wall_normal_velocities; d sigma reached 2.42 Pa for
    2.5 asked), steady after 9 windows (32 us) as the wall stress relaxed by 0.6 of its
    change per window."""
    from coupler.bvalue import run_bvalue_sweep

    config = coupled_config(prepared[0])
    summary = run_bvalue_sweep(config, [2.4e-5])
    row = summary["results"][0]
    assert row["steady"]
    assert row["B"] == pytest.approx(row["B_theory_lattice"], rel=0.05)
    assert row["B"] < row["B_theory_2d"]          # the paper's gap, explained
    assert abs(row["fluid_mass_change_rel"]) < 1e-9
    # what a coupled run of this specimen reports as its B: this test's, and none from a
    # test with another stress increment
    from coupler.prepare import load_specimen
    from coupler.undrained import measured_b

    created = str(load_specimen(config)[2]["created"])
    assert measured_b(config, 2.4e-5, created) == row["B"]
    assert measured_b(coupled_config(prepared[0], coupling={
        "bvalue_stress_increment_rel": 0.1}), 2.4e-5, created) is None


def test_undrained_biaxial_conserves_fluid_mass_and_raises_pore_pressure(prepared):
    """Mass between the platens conserved to round-off (the undrained constraint), the
    pore pressure responds, and the summary holds the keys of issues 4 and 5."""
    from coupler.undrained import run_undrained_biaxial

    config = coupled_config(prepared[0])
    s = run_undrained_biaxial(config)
    assert abs(s["fluid_mass_change_rel"]) < 1e-9
    assert any(p.endswith("_stress_path.png") for p in s["figures"])
    with pytest.raises(ConfigError, match="--restart: .* is a finished run"):
        run_undrained_biaxial(config, restart=True)
    assert abs(s["pore_pressure_final"]) > 0.01 * config.specimen.confining_stress
    for key in ("mode", "particles", "porosity", "area_change_rel", "p_final", "q_final",
                "stress_agreement_rel", "inertial_number", "wall_clock_s", "output", "beta",
                "B", "pore_pressure_initial", "pore_pressure_final", "lbm_steps",
                "step_time_split", "confining_stress_error_max",
                "pressure_in_particles_final", "reynolds_particle_max"):
        assert key in s
    assert math.isfinite(s["pressure_in_particles_final"])
    # the side pair's interval means stay within half of sigma_c of their target at
    # I = 1e-2 (measured 0.30; 0.28 before the moving-wall term's split of
    # lbm.walls.wall_normal_velocities, 0.35 without the loading ramp)
    assert 0.0 < s["confining_stress_error_max"] < 0.5
    # the pore pressure next to the two sides differs by less than a tenth of sigma_c
    # (measured 0.022; 0.14 before the split, when the side platens emptied the lattice
    # fluid of the particles touching them and drew pore fluid at node crossings)
    assert 0.0 < s["confining_stress_asymmetry_max"] < 0.1
    with h5py.File(s["output"], "r") as h5:
        ts = h5["timeseries"]
        assert len(ts["pore_pressure"]) == len(ts["axial_strain"]) >= 4
        # samples at 0, every sample_strain and the final strain, each taken at the first
        # LBM step on or past its strain, which moves at most 2 V_N dt_LBM / h_0 per step
        b = config.biaxial
        step = 2.0 * h5.attrs["platen_velocity"] * h5.attrs["lbm_dt"] / ts["height"][0]
        overshoot = ts["axial_strain"][...] - sample_strains(
            b.sample_strain, b.axial_strain_final, b.snapshot_strains)
        assert np.all((overshoot > -1e-12) & (overshoot < 1.001 * step)), overshoot / step
        # the side pair moves symmetrically (coupler.platens, "confining"): equal inward
        # speeds, so the specimen's centre stays put to round-off (1e-9 of a cell)
        np.testing.assert_array_equal(ts["speed_left"][...], ts["speed_right"][...])
        centre = 0.5 * (ts["position_left"][...] + ts["position_right"][...])
        assert np.ptp(centre) < 1e-9 * config.fluid.dx
        # the lattice's fluid rectangle spans the specimen to within a cell on each axis
        cells_x = ts["lattice_edge_right"][...] - ts["lattice_edge_left"][...] + 1
        cells_y = ts["lattice_edge_top"][...] - ts["lattice_edge_bottom"][...] + 1
        assert np.all(np.abs(cells_x * config.fluid.dx - ts["width"][...]) <= config.fluid.dx)
        assert np.all(np.abs(cells_y * config.fluid.dx - ts["height"][...]) <= config.fluid.dx)
        assert "fluid" in h5 and len(h5["fluid"]) == 1
        # the fluid is introduced at rest (no force on the skeleton), then loads it
        seepage = ts["seepage_q"][...]
        assert seepage[0] == 0.0 and np.all(np.isfinite(seepage)) and np.any(seepage != 0.0)
        # the particle Reynolds number: 0 before the first step, then positive; the summary
        # holds the largest sample's
        reynolds = ts["reynolds_particle"][...]
        assert reynolds[0] == 0.0 and np.all(reynolds[1:] > 0.0)
        assert s["reynolds_particle_max"] == reynolds.max()


def test_fp32_lattice_gives_the_undrained_response_of_the_fp64_one(prepared, tmp_path):
    """``[fluid] precision = "fp32"`` against fp64 on the same specimen and loading: the fluid
    mass between the platens conserved to fp32 round-off (bound 2e-10; measured -1.5e-11
    here in 282 LBM steps, -3.9e-11 on the demo over 1% strain, where the nearest float32
    weights, which sum past 1, gave 1.7e-9), and p', q and the pore pressure within 1e-6 of
    sigma_c of the fp64 run (measured 1.3e-8; the demo to 1% strain: 2.5e-6 relative)."""
    from coupler.undrained import run_undrained_biaxial

    base = prepared[0]
    runs = {}
    for precision in ("fp64", "fp32"):
        config = coupled_config(base, run={"output_dir": str(tmp_path / precision)},
                                fluid={"precision": precision},
                                biaxial={"axial_strain_final": 0.002})
        copy_specimen(base, config)
        runs[precision] = run_undrained_biaxial(config)
    assert abs(runs["fp32"]["fluid_mass_change_rel"]) < 2e-10
    sigma_c = base.specimen.confining_stress
    for key in ("p_final", "q_final", "pore_pressure_final"):
        assert abs(runs["fp32"][key] - runs["fp64"][key]) < 1e-6 * sigma_c, key
    assert abs(runs["fp64"]["pore_pressure_final"]) > 0.01 * sigma_c
    # a run continues only with its own settings: not in another precision, not further
    # than its lattice was sized for
    for changes in ({"fluid": {"precision": "fp32"}}, {"biaxial": {"axial_strain_final": 0.004}}):
        mixed = coupled_config(base, **{"run": {"output_dir": str(tmp_path / "fp64")},
                                        "biaxial": {"axial_strain_final": 0.002}, **changes})
        key = next(iter(next(iter(changes.values()))))
        with pytest.raises(ConfigError, match=rf"--restart: .* other settings of \[\w+\] {key}"):
            run_undrained_biaxial(mixed, restart=True)


def test_a_kept_mapping_changes_the_undrained_response_within_its_bound(prepared, tmp_path):
    """``[coupling] remap_distance = 1e-3`` against mapping at every step, same specimen and
    loading: fewer mappings than LBM steps, the fluid mass between the platens conserved as
    tightly (2e-15), and p', q and the pore pressure within 1e-3 sigma_c (measured here 60
    mappings in 282 steps and 6.9e-5 sigma_c; the demo to 1% strain, 6888 steps: at most
    1.3e-3 sigma_c, docs/lbm.md, Re-mapping)."""
    from coupler.undrained import run_undrained_biaxial

    base = prepared[0]
    runs = {}
    for distance in (0.0, 1e-3):
        config = coupled_config(base, run={"output_dir": str(tmp_path / f"d{distance}")},
                                coupling={"remap_distance": distance},
                                biaxial={"axial_strain_final": 0.002})
        copy_specimen(base, config)
        runs[distance] = run_undrained_biaxial(config)
    every, kept = runs[0.0], runs[1e-3]
    assert every["lattice_mappings"] == every["lbm_steps"]
    assert 1 < kept["lattice_mappings"] < every["lbm_steps"] / 2
    assert abs(kept["fluid_mass_change_rel"]) < 2e-15
    sigma_c = base.specimen.confining_stress
    for key in ("p_final", "q_final", "pore_pressure_final"):
        assert abs(kept[key] - every[key]) < 1e-3 * sigma_c, key


def test_killed_and_restarted_coupled_run_matches_the_uninterrupted_one(prepared, tmp_path):
    """Kill-and-restart: ``demlbm biaxial --mode coupled`` killed (SIGKILL) as soon as its
    first checkpoint (LBM step 100) is complete, then continued with ``--restart``, ends
    where the uninterrupted run ends.

    Tolerance 1e-3 relative on p', q and the pore pressure. The lattice and the platen
    controller restart bit for bit; LIGGGHTS restarts from its restart file with the
    platens re-created, so their contact history and the neighbour order are rebuilt: not
    bit-identical, this bound is what is claimed."""
    from tests.coupler.coupled_cli import check_kill_and_restart

    check_kill_and_restart(prepared[0], tmp_path, ranks=1)


def test_a_restart_with_a_smaller_final_strain_stops_there(prepared, tmp_path):
    """Killed at its first checkpoint (strain ~5e-5, its next sample at 5e-4, its snapshot
    at 0 written), continued with axial_strain_final = 3e-4 and snapshot_strains = [2e-4]:
    it ends 0-1 LBM step past 3e-4, not at the sample the checkpoint expected next, and
    takes the new snapshot (the snapshots still to come are chosen by strain, not by
    their count)."""
    from tests.coupler.coupled_cli import kill_after_first_checkpoint, run_biaxial

    base = prepared[0]
    config = coupled_config(base, run={"output_dir": str(tmp_path)})
    copy_specimen(base, config)
    kill_after_first_checkpoint(config, tmp_path / "killed.toml", ranks=1)
    shorter = coupled_config(base, run={"output_dir": str(tmp_path)},
                             biaxial={"axial_strain_final": 3e-4, "snapshot_strains": [2e-4]})
    summary = run_biaxial(shorter, tmp_path / "shorter.toml", 1, "--restart")
    with h5py.File(summary["output"], "r") as h5:
        step = (2.0 * h5.attrs["platen_velocity"] * h5.attrs["lbm_dt"]
                / h5["timeseries"]["height"][0])
        assert h5["timeseries"]["axial_strain"][-1] == summary["axial_strain"]
        snapshots = [h5["snapshots"][n].attrs["axial_strain"] for n in sorted(h5["snapshots"])]
        assert len(h5["fluid"]) == len(snapshots) == 2
    assert 0.0 <= summary["axial_strain"] - 3e-4 < 1.001 * step
    assert snapshots[0] == 0.0 and 0.0 <= snapshots[1] - 2e-4 < 1.001 * step


def test_a_run_stopped_by_sigterm_checkpoints_refuses_a_new_start_and_continues(prepared,
                                                                                tmp_path):
    """SIGTERM (a batch system's stop) after the first checkpoint: the run writes a
    checkpoint at the step it stopped at, says how to continue and exits with 128 + 15.
    The same command without ``--restart`` is refused (it would overwrite the samples
    written); with ``--restart`` the run ends with every sample of its schedule once, in
    order, and leaves no checkpoint behind."""
    import re
    import signal
    import subprocess

    from coupler.checkpoint import checkpoint_dir, read_checkpoint
    from lbm.launch import ROOT
    from tests.coupler.coupled_cli import biaxial_command, kill_after_first_checkpoint, run_biaxial

    base = prepared[0]
    config = coupled_config(base, run={"output_dir": str(tmp_path)})
    copy_specimen(base, config)
    toml = tmp_path / "run.toml"
    code, err = kill_after_first_checkpoint(config, toml, 1, signal.SIGTERM)
    assert code == 128 + signal.SIGTERM, err[-2000:]
    stopped = re.search(r"stopped by SIGTERM at LBM step (\d+) .*--restart", err)
    assert stopped, err[-2000:]
    output = tmp_path / "biaxial_coupled_2.4e-05.h5"
    *_, dem_file = read_checkpoint(checkpoint_dir(output))
    assert dem_file.name == f"dem.{stopped.group(1)}.restart"
    assert int(stopped.group(1)) >= 100

    cmd, env = biaxial_command(config, toml, 1)
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "is an unfinished run" in again.stderr, again.stderr[-2000:]

    summary = run_biaxial(config, toml, 1, "--restart")
    strains = sample_strains(config.biaxial.sample_strain, config.biaxial.axial_strain_final,
                             config.biaxial.snapshot_strains)
    with h5py.File(summary["output"], "r") as h5:
        written = h5["timeseries"]["axial_strain"][...]
    assert len(written) == len(strains) and np.all(np.diff(written) > 0)
    assert not checkpoint_dir(output).exists()


def test_a_dx_given_to_eight_digits_opens_the_prepared_slab(prepared):
    """The slab's cells from a dx rounded to 8 digits: the configuration's slab 5e-9 thicker
    than the prepared one (which a tolerance of 1e-9 refused) opens, as a whole number of
    cells does to 1e-6 (``coupler.fluid.slab_cells``); 1e-4 thicker is refused, naming the
    fix."""
    from coupler.coupled_run import open_coupled_run

    base = coupled_config(prepared[0])
    cells = round(base.specimen.thickness / base.fluid.dx)
    close = coupled_config(prepared[0], fluid={"dx": base.specimen.thickness / cells
                                               * (1 + 5e-9)})
    run, _ = open_coupled_run(close, close.run.path / "dx_rounded.log")
    run.close()
    far = coupled_config(prepared[0], fluid={"dx": base.specimen.thickness / cells * (1 + 1e-4)})
    with pytest.raises(ConfigError, match="re-run 'demlbm prepare'"):
        open_coupled_run(far, far.run.path / "dx_far.log")
