"""``demlbm compare`` reuses a result file only when it is complete, was sheared from the
specimen now in the output directory (a re-prepared specimen must not be compared with old
runs) and with the configuration of now (a changed rate or fluid is run again)."""

from __future__ import annotations

from coupler.compare import reusable
from coupler.config import config_from_dict
from coupler.output import COUPLED_SECTIONS, CV_SECTIONS, ResultFile, read_result


def _config(tmp_path, **sections):
    return config_from_dict({"run": {"output_dir": str(tmp_path)}, **sections})


def _result(path, config, specimen_created, complete=True):
    with ResultFile(path, "biaxial", config, mode="cv") as h5:
        h5.set_attrs(specimen_created=specimen_created)
        if complete:
            h5.write_summary({"q_final": 1.0})


def test_results_of_another_specimen_or_unfinished_are_not_reused(tmp_path):
    config = _config(tmp_path)
    with ResultFile(tmp_path / "specimen.h5", "specimen", config):
        pass
    created = str(read_result(tmp_path / "specimen.h5").attrs["created"])
    _result(tmp_path / "same.h5", config, created)
    _result(tmp_path / "old.h5", config, "2026-01-01T00:00:00+00:00")
    _result(tmp_path / "killed.h5", config, created, complete=False)
    assert reusable(tmp_path / "same.h5", created, config, COUPLED_SECTIONS)
    assert not reusable(tmp_path / "old.h5", created, config, COUPLED_SECTIONS)
    assert not reusable(tmp_path / "killed.h5", created, config, COUPLED_SECTIONS)
    assert not reusable(tmp_path / "missing.h5", created, config, COUPLED_SECTIONS)


def test_results_of_another_configuration_are_not_reused(tmp_path):
    created = "2026-12-18T00:00:00+00:00"
    config = _config(tmp_path)
    _result(tmp_path / "run.h5", config, created)
    faster = _config(tmp_path, biaxial={"inertial_number": 1e-2})
    fp32 = _config(tmp_path, fluid={"precision": "fp32"})
    assert not reusable(tmp_path / "run.h5", created, faster, CV_SECTIONS)
    assert not reusable(tmp_path / "run.h5", created, fp32, COUPLED_SECTIONS)
    # DEM-CV has no fluid: a changed [fluid] keeps its result
    assert reusable(tmp_path / "run.h5", created, fp32, CV_SECTIONS)
    # a run to a larger strain, sampled elsewhere, stands for a shorter one, not the reverse
    shorter = _config(tmp_path, biaxial={"axial_strain_final": 0.05, "sample_strain": 2e-3,
                                         "snapshot_strains": [0.0, 0.05]})
    longer = _config(tmp_path, biaxial={"axial_strain_final": 0.2})
    assert reusable(tmp_path / "run.h5", created, shorter, COUPLED_SECTIONS)
    assert not reusable(tmp_path / "run.h5", created, longer, COUPLED_SECTIONS)
