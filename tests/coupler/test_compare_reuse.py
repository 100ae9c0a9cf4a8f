"""``demlbm compare`` reuses a result file only when it was sheared from the specimen now in
the output directory (a re-prepared specimen must not be compared with old runs)."""

from __future__ import annotations

from coupler.compare import sheared_from
from coupler.config import config_from_dict
from coupler.output import ResultFile, read_result


def test_results_of_another_specimen_are_not_reused(tmp_path):
    config = config_from_dict({"run": {"output_dir": str(tmp_path)}})
    with ResultFile(tmp_path / "specimen.h5", "specimen", config):
        pass
    created = str(read_result(tmp_path / "specimen.h5").attrs["created"])
    with ResultFile(tmp_path / "same.h5", "biaxial", config, mode="cv") as h5:
        h5.set_attrs(specimen_created=created)
    with ResultFile(tmp_path / "old.h5", "biaxial", config, mode="cv") as h5:
        h5.set_attrs(specimen_created="2026-01-01T00:00:00+00:00")
    assert sheared_from(tmp_path / "same.h5", created)
    assert not sheared_from(tmp_path / "old.h5", created)
    assert not sheared_from(tmp_path / "missing.h5", created)
