"""The ``demlbm`` command's error paths: a user sees what is wrong and a non-zero status."""

import pytest

from coupler.cli import main


def test_unknown_validation_case_names_the_known_ones(capsys):
    assert main(["validate", "no-such-case"]) == 2
    err = capsys.readouterr().err
    assert "unknown case 'no-such-case'" in err and "restitution" in err and "drag" in err


@pytest.mark.parametrize("options, message", [
    (["--solid-fraction", "0.3"], "solid_fraction must be one of"),
    (["--solid-fraction", "0.216", "--cells-per-diameter", "4"], "own periodic image along x"),
])
def test_drag_options_it_cannot_run_end_with_the_reason(options, message, capsys):
    assert main(["validate", "drag", *options]) == 2
    assert message in capsys.readouterr().err


def test_bad_config_key_is_reported_with_its_section(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[specimen]\nmin_diameter = -1e-6\n")
    assert main(["prepare", str(cfg)]) == 2
    assert "[specimen] min_diameter" in capsys.readouterr().err


def test_missing_specimen_tells_to_run_prepare(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[run]\noutput_dir = "{tmp_path / "out"}"\n')
    assert main(["biaxial", str(cfg), "--mode", "coupled"]) == 2
    assert "demlbm prepare" in capsys.readouterr().err


def test_restart_of_a_run_without_checkpoints_is_refused(capsys):
    # DEM-CV and drained runs write no checkpoint: --restart would start them again and
    # overwrite their result, so it is refused before anything runs
    for mode in ("cv", "drained"):
        assert main(["biaxial", "examples/demo.toml", "--mode", mode, "--restart"]) == 2
        assert "--restart continues a coupled run" in capsys.readouterr().err


def test_serial_experiments_refuse_to_run_on_several_mpi_ranks(monkeypatch, capsys):
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    for argv in (["biaxial", "examples/demo.toml", "--mode", "cv"],
                 ["bvalue", "examples/demo.toml"]):
        assert main(argv) == 2
        assert "only 'biaxial --mode coupled' runs on several ranks" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["abc", "-1e-6", ""])
def test_compressibility_list_rejects_non_positive_or_non_numbers(text, capsys):
    with pytest.raises(SystemExit):
        main(["bvalue", "examples/demo.toml", "--compressibility", text])


def test_info_reports_every_dependency_and_whether_openmp_loads(capsys):
    """``demlbm info --json`` on this machine, with the real LIGGGHTS library: everything
    found, as ``make setup`` installs it all, libgomp1 included, so that the kernels of a
    run take numba's OpenMP layer (:mod:`coupler.threading_layer`)."""
    import json

    assert main(["info", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    deps = report["dependencies"]
    assert {"numba", "mpi4py", "liggghts_library", "openmp_runtime"} <= set(deps)
    assert report["ok"] and all(dep["found"] for dep in deps.values()), deps


def test_compare_without_a_specimen_tells_to_run_prepare(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[run]\noutput_dir = "{tmp_path / "out"}"\n')
    assert main(["compare", str(cfg)]) == 2
    assert "no prepared specimen" in capsys.readouterr().err


def test_restart_without_a_result_file_is_refused_before_anything_runs(tmp_path, capsys):
    # with the result file gone, the settings it was run with cannot be checked
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[run]\noutput_dir = "{tmp_path / "out"}"\n')
    assert main(["biaxial", str(cfg), "--mode", "coupled", "--restart"]) == 2
    assert "--restart: there is no result file" in capsys.readouterr().err


@pytest.mark.parametrize("make, message", [
    (lambda d: d, "is not an HDF5 result file"),
    (lambda d: d / "missing.h5", "does not exist"),
    (lambda d: (d / "notes.h5").write_text("text") and d / "notes.h5",
     "is not an HDF5 result file"),
])
def test_plot_of_something_that_is_no_result_file_names_it(make, message, tmp_path, capsys):
    assert main(["plot", str(make(tmp_path))]) == 2
    assert message in capsys.readouterr().err


def test_json_summaries_are_strict_json_with_null_for_what_was_not_measured(capsys):
    import json

    import numpy as np

    from coupler.cli import _print_json

    _print_json({"B": float("nan"), "rows": [np.float32("inf"), np.float64(0.5), 2, True],
                 "array": np.array([np.nan, 1.5])})
    text = capsys.readouterr().out
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == {
        "B": None, "rows": [None, 0.5, 2, True], "array": [None, 1.5]}
