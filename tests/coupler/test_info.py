"""``demlbm info`` (coupler.info) with the real MPI and LIGGGHTS libraries."""

import json

from coupler.info import collect_info, format_info


def test_info_has_no_nul_and_leaves_no_file_in_the_working_directory(tmp_path, monkeypatch):
    """Open MPI's version string ends in a NUL, which the report strips (JSON would show it
    as ``\\u0000``, the text report as a raw byte); and neither the library instance nor
    ``liggghts -h`` may write ``log.liggghts`` (or anything else) into the working
    directory."""
    monkeypatch.chdir(tmp_path)
    report = collect_info()
    assert "\\u0000" not in json.dumps(report)
    assert "\x00" not in format_info(report)
    assert report["dependencies"]["mpi_library"]["found"]
    assert list(tmp_path.iterdir()) == []
