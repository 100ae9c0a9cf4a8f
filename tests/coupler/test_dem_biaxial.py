"""Biaxial tests with real LIGGGHTS (64-particle specimen, 2 % axial strain): the
constant-area rule, the drained servo, the reported inertial number, the HDF5 layout, the
figures and the VTK output."""

from __future__ import annotations

import re

import numpy as np
import pytest

from coupler.biaxial import next_sample_strain, sample_strains
from coupler.output import read_result
from tests.coupler.conftest import copy_specimen, small_config


def test_cv_keeps_the_area_constant_within_1e_4(sheared_cv):
    _, summary = sheared_cv
    assert summary["area_change_rel"] < 1e-4
    series = read_result(summary["output"]).timeseries
    assert np.max(np.abs(series["area_change_rel"])) < 1e-4


def test_samples_snapshots_and_the_end_land_on_their_strains_within_one_step(sheared_cv):
    # the last control interval before each target is cut short; the strain moves
    # 2 V_N dt / h_0 per DEM step, so each sample sits 0 to 1 step past its target
    config, summary = sheared_cv
    result = read_result(summary["output"])
    b = config.biaxial
    step = (2.0 * result.attrs["platen_velocity"] * result.attrs["timestep"]
            / result.timeseries["height"][0])
    targets = sample_strains(b.sample_strain, b.axial_strain_final, b.snapshot_strains)
    overshoot = result.timeseries["axial_strain"] - targets
    assert np.all((overshoot > -1e-12) & (overshoot < 1.001 * step)), overshoot / step
    overshoot = np.array([s["axial_strain"] for s in result.snapshots]) - b.snapshot_strains
    assert np.all((overshoot > -1e-12) & (overshoot < 1.001 * step)), overshoot / step
    assert 0.0 <= summary["axial_strain"] - b.axial_strain_final < 1.001 * step


def test_where_a_run_samples_does_not_change_what_it_computes(prepared, tmp_path):
    # a strain inside a control interval splits it in two runs with the speeds kept, so two
    # runs sampled at different strains agree bit for bit at their common final strain
    from coupler.biaxial import run_biaxial

    base, _ = prepared
    final = []
    for k, sampling in enumerate(({"sample_strain": 1e-3, "snapshot_strains": [0.0]},
                                  {"sample_strain": 7e-4, "snapshot_strains": [0.0, 0.0015]})):
        config = small_config(tmp_path / str(k), biaxial={"axial_strain_final": 0.004,
                                                          **sampling})
        copy_specimen(base, config)
        stale = config.run.path / "vtk_cv" / "snapshot_0.0100.vtk"   # of an earlier run
        stale.parent.mkdir()
        stale.write_text("old")
        series = read_result(run_biaxial(config, "cv")["output"]).timeseries
        final.append({key: column[-1] for key, column in series.items()})
        assert sorted(p.name for p in stale.parent.iterdir()) == [
            f"snapshot_{e:.4f}.vtk" for e in sampling["snapshot_strains"]]
    assert final[0]["step"] == final[1]["step"]
    for key in ("axial_strain", "p", "q", "position_left", "force_top", "coordination"):
        assert final[0][key] == final[1][key], key


def test_cv_shearing_builds_deviatoric_stress(sheared_cv):
    _, summary = sheared_cv
    assert summary["q_final"] > 2 * summary["q_initial"]


def test_inertial_number_is_reported_and_near_the_target(sheared_cv):
    config, summary = sheared_cv
    # V_N is set for I = 1e-3 at the initial p'; p' changes while shearing
    assert summary["inertial_number"] == pytest.approx(config.biaxial.inertial_number, rel=0.5)
    series = read_result(summary["output"]).timeseries
    assert np.all(np.isfinite(series["inertial_number"][1:]))
    # the first sample, before any step, reads the target at the start's p' (1e-6: the
    # side platens already carry the area-keeping speed; they read at rest, I/2, before)
    assert series["inertial_number"][0] == pytest.approx(config.biaxial.inertial_number,
                                                         rel=1e-6)


def test_result_file_layout_is_readable(sheared_cv):
    config, summary = sheared_cv
    result = read_result(summary["output"])
    assert (result.attrs["kind"], result.attrs["mode"]) == ("biaxial", "cv")
    columns = {"time", "axial_strain", "volumetric_strain", "p", "q", "ratio", "wall_p",
               "stress_agreement_rel", "coordination", "inertial_number", "position_left",
               "force_top", "stress_right", "external_force_left"}
    assert columns <= set(result.timeseries)
    lengths = {len(v) for v in result.timeseries.values()}
    assert len(lengths) == 1 and lengths.pop() > 5
    strains = [s["axial_strain"] for s in result.snapshots]
    assert len(strains) == len(config.biaxial.snapshot_strains)
    n = config.specimen.n_particles
    assert all(s["stress"].shape == (n, 2, 2) for s in result.snapshots)
    # the final state, as at the last sample
    assert result.particles["positions"].shape == (n, 3)
    assert result.particles["stress"].shape == (n, 2, 2)


def test_figures_and_vtk_files_are_written(sheared_cv):
    config, summary = sheared_cv
    names = {p.split("/")[-1] for p in summary["figures"]}
    for stem in ("stress_path", "stress_ratio", "velocity", "velocity_fluctuations",
                 "particle_stress"):
        assert any(re.fullmatch(rf"biaxial_cv_{stem}(_[\d.]+pct)?\.png", name)
                   for name in names), stem
    vtk = sorted((config.run.path / "vtk_cv").glob("*.vtk"))
    assert len(vtk) == len(config.biaxial.snapshot_strains)
    assert vtk[0].read_text().startswith("# vtk DataFile Version 3.0")


def test_plot_draws_a_biaxial_result_and_names_a_file_without_figures(sheared_cv):
    from coupler.output import ResultFileError
    from coupler.plots import plot_file

    config, summary = sheared_cv
    stale = config.run.path / "biaxial_cv_velocity_9.9pct.png"   # of an earlier run
    stale.write_bytes(b"")
    assert {p.name for p in plot_file(summary["output"])} >= {
        "biaxial_cv_stress_path.png", "biaxial_cv_stress_ratio.png"}
    assert not stale.exists()
    with pytest.raises(ResultFileError, match="a specimen file has no figures"):
        plot_file(config.run.path / "specimen.h5")


def test_plot_result_redraws_from_the_hdf5(sheared_cv):
    from coupler.plots import plot_result

    _, summary = sheared_cv
    paths = plot_result(summary["output"])
    assert paths and all(p.stat().st_size > 0 for p in paths)


def test_cv_equivalent_pore_pressure_starts_at_zero_and_is_drawn_in_the_comparison(
        sheared_cv, tmp_path):
    """DEM-CV's equivalent pore pressure sigma_c - sigma'_xx starts within 1% of sigma_c of
    zero (the specimen was consolidated to sigma_c, each platen within 1% of it, and the
    side platens' stress is their mean) and the comparison figure is drawn from it."""
    from coupler.compare import cv_pore_pressure, draw_comparison

    config, summary = sheared_cv
    cv = read_result(summary["output"])
    sigma_c = config.specimen.confining_stress
    u = cv_pore_pressure(cv)
    assert abs(u[0]) < 0.01 * sigma_c
    paths = draw_comparison(cv, {}, tmp_path)
    assert paths[0].name == "compare_stress_paths.png" and paths[0].stat().st_size > 0


def test_drained_side_platens_hold_the_confining_stress(prepared, capsys):
    from coupler.biaxial import SIDE_STRESS_TOLERANCE, run_biaxial

    config, _ = prepared
    summary = run_biaxial(config, "drained")
    series = read_result(summary["output"]).timeseries
    side = 0.5 * (series["stress_left"] + series["stress_right"])
    sigma_c = config.specimen.confining_stress
    assert summary["side_stress_error_final"] == pytest.approx(abs(side[-1] - sigma_c) / sigma_c)
    # the run warns when it ended further than 5% from sigma_c, and only then
    warned = "warning: the side platens ended" in capsys.readouterr().err
    assert warned == (summary["side_stress_error_final"] > SIDE_STRESS_TOLERANCE)
    # servo on the side platens; shearing at I = 1e-3 leaves a dynamic error: 10 % on the
    # mean over the run, and the volume changes (dilation or contraction)
    assert np.mean(side[1:]) == pytest.approx(config.specimen.confining_stress, rel=0.1)
    assert summary["q_final"] > 0
    assert np.max(np.abs(series["volumetric_strain"])) > 1e-4


def test_sample_strains_hold_the_grid_the_snapshots_and_the_end_once_each():
    np.testing.assert_allclose(sample_strains(2e-3, 0.02, [0.0, 0.01]),
                               np.arange(11) * 2e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(sample_strains(1e-3, 0.0025, [0.0015]),
                                  [0.0, 0.001, 0.0015, 0.002, 0.0025])
    np.testing.assert_array_equal(sample_strains(0.3, 0.02, []), [0.0, 0.02])
    schedule = sample_strains(1e-3, 0.0025, [])
    assert next_sample_strain(schedule, 0.0) == 0.001
    assert next_sample_strain(schedule, 0.001 - 1e-14) == 0.002    # within the tolerance
    assert next_sample_strain(schedule, 0.0026) == 0.0025
