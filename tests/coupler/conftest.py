"""Shared fixtures of the DEM tests: one small prepared specimen (real LIGGGHTS) per session.

The specimen has 64 particles (about 8 across), enough for contacts on every platen and a
static equilibrium, small enough that preparation takes well under a minute on one core.
"""

from __future__ import annotations

import shutil

import pytest

from coupler.config import config_from_dict


def small_config(output_dir, **sections):
    """A validated Config of a 64-particle specimen in ``output_dir``; ``sections`` override
    whole TOML tables, e.g. ``biaxial={"axial_strain_final": 0.02}``."""
    data = {
        "run": {"output_dir": str(output_dir), "seed": 7},
        "specimen": {"n_particles": 64},
        "biaxial": {"axial_strain_final": 0.02, "snapshot_strains": [0.0, 0.01],
                    "sample_strain": 2e-3, "inertial_number": 1e-3},
    }
    for name, table in sections.items():
        data[name] = {**data.get(name, {}), **table}
    return config_from_dict(data)


def copy_specimen(base, config):
    """Copy the prepared specimen of config ``base`` into ``config``'s output directory."""
    config.run.path.mkdir(parents=True, exist_ok=True)
    for name in ("specimen.h5", "specimen.restart"):
        shutil.copy(base.run.path / name, config.run.path / name)


@pytest.fixture(scope="session")
def prepared(tmp_path_factory):
    """(config, summary) of a prepared 64-particle specimen (``run_prepare``)."""
    pytest.importorskip("coupler.liggghts")
    from coupler.liggghts import LiggghtsNotFound, load_library

    try:
        load_library()
    except LiggghtsNotFound as err:
        pytest.skip(str(err))
    from coupler.prepare import run_prepare

    config = small_config(tmp_path_factory.mktemp("specimen"))
    return config, run_prepare(config)


@pytest.fixture(scope="session")
def sheared_cv(prepared):
    """(config, summary) of a DEM-CV run of the prepared specimen to 2 % axial strain."""
    from coupler.biaxial import run_biaxial

    config, _ = prepared
    return config, run_biaxial(config, "cv")
