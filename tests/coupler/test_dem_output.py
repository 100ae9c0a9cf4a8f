"""Result files and VTK output (pure): time series are flushed row by row, new columns are
NaN-padded, a reopened file continues after a checkpoint, VTK files are well formed."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from coupler.config import config_from_dict
from coupler.output import ResultFile, ResultFileError, read_result, reopen_result
from coupler.vtk import write_particles_vtk


def test_time_series_accept_new_columns_padded_with_nan(tmp_path):
    path = tmp_path / "r.h5"
    with ResultFile(path, "biaxial", config_from_dict({}), mode="cv") as h5:
        h5.append({"time": 0.0, "p": 1.0})
        h5.append({"time": 1.0, "p": 2.0, "pore_pressure": 5.0})
    series = read_result(path).timeseries
    np.testing.assert_array_equal(series["p"], [1.0, 2.0])
    assert np.isnan(series["pore_pressure"][0]) and series["pore_pressure"][1] == 5.0


def test_rows_are_readable_while_the_file_is_still_open(tmp_path):
    path = tmp_path / "r.h5"
    h5 = ResultFile(path, "biaxial", config_from_dict({}))
    h5.append({"time": 0.0})
    h5.append({"time": 1.0})
    assert len(read_result(path).timeseries["time"]) == 2  # flushed: a killed run keeps it
    h5.close()


def test_reopened_file_continues_after_the_checkpointed_rows_and_snapshots(tmp_path):
    # a killed run wrote 5 samples and 3 snapshots and fluid fields; its checkpoint knew of
    # 3 and 2: the restart writes the rest again, each once
    path = tmp_path / "r.h5"
    particles = {"positions": np.zeros((1, 3)), "radii": np.ones(1)}
    with ResultFile(path, "biaxial", config_from_dict({}), mode="coupled") as h5:
        for t in range(5):
            h5.append({"time": float(t)})
        for strain in (0.0, 0.01, 0.02):
            h5.write_snapshot(particles, strain, time=strain)
            h5.write_fluid_field({"pressure": np.zeros((2, 2))}, strain)
    with reopen_result(path, rows=3, snapshots=2) as h5:
        h5.append({"time": 10.0})
        h5.write_snapshot(particles, 0.02, time=0.02)
        h5.write_fluid_field({"pressure": np.zeros((2, 2))}, 0.02)
    result = read_result(path)
    np.testing.assert_array_equal(result.timeseries["time"], [0.0, 1.0, 2.0, 10.0])
    assert result.attrs["mode"] == "coupled"
    with h5py.File(path, "r") as h5:
        for group in ("snapshots", "fluid"):
            assert [h5[group][n].attrs["axial_strain"] for n in sorted(h5[group])] == [
                0.0, 0.01, 0.02]


def test_a_file_written_again_since_its_checkpoint_is_not_continued(tmp_path):
    # a new run started over a killed one: 1 sample left where the checkpoint knew of 3;
    # continuing would leave a gap in the time series, so it is refused, the file untouched
    path = tmp_path / "r.h5"
    with ResultFile(path, "biaxial", config_from_dict({}), mode="coupled") as h5:
        h5.append({"time": 0.0})
    with pytest.raises(ResultFileError, match="holds 1 samples, its checkpoint expects 3"):
        reopen_result(path, rows=3, snapshots=0)
    np.testing.assert_array_equal(read_result(path).timeseries["time"], [0.0])


def test_vtk_file_lists_every_particle_with_its_data(tmp_path):
    n = 3
    particles = {"positions": np.arange(9.0).reshape(n, 3), "radii": np.ones(n),
                 "ids": np.arange(1, n + 1), "velocities": np.zeros((n, 3)),
                 "stress": np.tile(np.eye(2), (n, 1, 1))}
    text = write_particles_vtk(tmp_path / "p.vtk", particles).read_text()
    assert text.startswith("# vtk DataFile Version 3.0")
    for header in (f"POINTS {n} double", f"POINT_DATA {n}", "VECTORS velocity double",
                   "TENSORS stress double", "SCALARS radius double 1"):
        assert header in text


def test_bvalue_rows_are_those_of_this_specimen_and_settings_and_a_sweep_keeps_them(tmp_path):
    # a B-value file holds one group per compressibility (the row in its attributes); a
    # coupled run takes B only from a test of its own specimen and settings, and a new
    # sweep keeps those and removes the rest
    from coupler.bvalue import keep_matching_tests
    from coupler.output import bvalue_rows, config_json

    config = config_from_dict({"run": {"output_dir": str(tmp_path)}})
    other = config_from_dict({"run": {"output_dir": str(tmp_path)},
                              "coupling": {"bvalue_stress_increment_rel": 0.1}})
    other_beta = config_from_dict({"run": {"output_dir": str(tmp_path)},
                                   "fluid": {"compressibility": 1e-6},
                                   "coupling": {"bvalue_compressibilities": [1e-6]}})
    path = tmp_path / "bvalue.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs["kind"] = "bvalue"
        for beta, cfg, created in ((2.4e-5, config, "A"), (1e-5, other, "A"),
                                   (5e-6, config, "B"), (7e-6, other_beta, "A"), (3e-6, None, "")):
            g = h5.create_group(f"beta_{beta:.3g}")
            g.attrs.update(beta=beta, B=0.5, steady=True)
            if cfg is not None:        # the last: a group of an older file, without them
                g.attrs.update(config=config_json(cfg), specimen_created=created)
    rows = bvalue_rows(path, config, "A")
    assert [r["beta"] for r in rows] == [7e-6, 2.4e-5]
    assert rows[0]["steady"] is True and "config" not in rows[0]
    assert len(bvalue_rows(path)) == 5                     # all of them, for the figure
    keep_matching_tests(path, config, "A")
    with h5py.File(path, "r") as h5:
        assert sorted(h5) == ["beta_2.4e-05", "beta_7e-06"]
        assert h5.attrs["kind"] == "bvalue" and h5.attrs["config"] == config_json(config)
    # a sweep killed before its first test ended leaves a file without groups: no rows
    fresh = tmp_path / "fresh.h5"
    keep_matching_tests(fresh, config, "A")
    assert bvalue_rows(fresh, config, "A") == []
    from coupler.output import ResultFileError
    from coupler.plots import plot_file

    with pytest.raises(ResultFileError, match="nothing to draw yet .no finished B-value test"):
        plot_file(fresh)


def test_an_interrupted_coupled_run_is_continuable_only_as_it_was(tmp_path):
    """``coupler.undrained.continuable`` (what ``demlbm compare`` and ``demo`` continue by
    themselves): an unfinished result file with a checkpoint, from the same specimen and
    with the same settings; not once finished, from another specimen, with another
    setting that shapes the run, or without the checkpoint's state file."""
    from coupler.checkpoint import STATE_FILE, checkpoint_dir
    from coupler.undrained import continuable, result_path

    config = config_from_dict({"run": {"output_dir": str(tmp_path)}})
    beta = 2.4e-5
    path = result_path(config, beta)
    with ResultFile(path, "biaxial", config, mode="coupled") as h5:
        h5.set_attrs(specimen_created="today")
        h5.append({"time": 0.0})
    assert not continuable(config, beta, "today")           # no checkpoint yet
    state = checkpoint_dir(path) / STATE_FILE
    state.parent.mkdir()
    state.write_bytes(b"")
    assert continuable(config, beta, "today")
    assert not continuable(config, beta, "yesterday")
    faster = config_from_dict({"run": {"output_dir": str(tmp_path)},
                               "biaxial": {"inertial_number": 2e-3}})
    assert not continuable(faster, beta, "today")
    with reopen_result(path, rows=1, snapshots=0) as h5:
        h5.write_summary({"p_final": 1.0})
    assert not continuable(config, beta, "today")
