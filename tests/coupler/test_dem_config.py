"""Configuration: impossible or unknown input is rejected before LIGGGHTS starts, with the
offending ``[section] key`` named in the message."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from coupler.config import ConfigError, config_from_dict, critical_timestep, load_config

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"specimen": {"min_diameter": -1e-6}},
         "[specimen] min_diameter = -1e-06: must be positive"),
        ({"specimen": {"min_diameter": 2e-6, "max_diameter": 1e-6}}, "[specimen] min_diameter"),
        ({"specimen": {"target_porosity": 1.2}}, "[specimen] target_porosity"),
        ({"specimen": {"target_porosity": 0.0}}, "[specimen] target_porosity"),
        ({"specimen": {"n_particles": 1}}, "[specimen] n_particles"),
        ({"specimen": {"thickness_factor": 0.9}}, "[specimen] thickness_factor"),
        ({"specimen": {"n_particle": 10}}, "did you mean 'n_particles'"),
        ({"specimen": {"density": "heavy"}}, "[specimen] density"),
        ({"specimen": {"consolidation_friction": 0.8}}, "[specimen] consolidation_friction"),
        ({"material": {"model": "hertz"}}, "[material] model"),
        ({"material": {"restitution": 1.5}}, "[material] restitution"),
        ({"dem": {"timestep": 1e-6}}, "[dem] timestep"),
        ({"biaxial": {"platen_velocity": 1e-3, "inertial_number": 1e-3}},
         "exactly one of platen_velocity"),
        ({"specimen": {"thickness_factor": float("nan")}},
         "[specimen] thickness_factor = nan: must be a finite number"),
        ({"material": {"friction": float("inf")}}, "[material] friction = inf: must be a finite"),
        ({"coupling": {"bvalue_compressibilities": [float("inf")]}},
         "[coupling] bvalue_compressibilities = inf: must be a finite number"),
        ({"biaxial": {"snapshot_strains": [0.5]}}, "[biaxial] snapshot_strains"),
        ({"fluid": {"tau": 1.0, "compressibility": 1e-6}}, "[fluid] tau"),
        ({"fluid": {"tau": 0.4}}, "[fluid] tau"),
        ({"fluid": {"precision": "fp16"}}, "[fluid] precision = 'fp16': must be one of fp64, fp32"),
        ({"fluid": {"grid_offset": [1.0, 0.0]}}, "[fluid] grid_offset = [1.0, 0.0]: must be two"),
        ({"fluid": {"grid_offset": [0.5]}}, "[fluid] grid_offset"),
        ({"coupling": {"remap_distance": 0.5}}, "[coupling] remap_distance = 0.5: must be in"),
        ({"coupling": {"mach_limit": 1.5}}, "[coupling] mach_limit = 1.5: must not exceed 1"),
        ({"coupling": {"remap_distance": -1e-3}}, "[coupling] remap_distance"),
        ({"coupling": {"loading_ramp_crossings": -1.0}},
         "[coupling] loading_ramp_crossings = -1.0: must be 0"),
        ({"coupling": {"loading_ramp_crossings": float("inf")}},
         "[coupling] loading_ramp_crossings = inf: must be a finite number"),
        ({"coupling": {"bvalue_compressibilities": [-1e-6]}},
         "[coupling] bvalue_compressibilities"),
        ({"specimens": {}}, "did you mean [specimen]"),
    ],
)
def test_config_rejects_bad_input_naming_the_key(data, fragment):
    with pytest.raises(ConfigError) as err:
        config_from_dict(data)
    assert fragment in str(err.value)


def test_the_platen_velocity_alone_sets_v_n_and_the_inertial_number_is_the_default():
    # TOML has no null: giving only platen_velocity must not count as giving both
    assert config_from_dict({"biaxial": {"platen_velocity": 1e-3}}).biaxial.inertial_number is None
    assert config_from_dict({}).biaxial.inertial_number == 1e-3


@pytest.mark.parametrize(("content", "fragment"), [
    (None, "cannot be read as a configuration file"),     # a directory
    (b"[run]\nseed = \xff\n", "not valid TOML"),
])
def test_a_file_that_is_not_a_readable_toml_is_a_config_error(tmp_path, content, fragment):
    path = tmp_path / "config"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=fragment):
        load_config(path)


def test_default_timestep_is_the_safety_factor_times_t_min_of_eq_26():
    config = config_from_dict({})
    # Eqs. 25-26 with the hysteretic model's stiffest spring E_r K^n = 100 * 1.43e-2 N/m
    # and the smallest sphere (0.71 um, 2650 kg/m^3): T_min = 2 pi sqrt(m / k).
    mass = 2650.0 * math.pi / 6.0 * (0.71e-6) ** 3
    t_min = 2.0 * math.pi * math.sqrt(mass / (100 * 1.43e-2))
    assert critical_timestep(config) == pytest.approx(t_min, rel=1e-12)
    assert config.timestep == pytest.approx(0.1 * t_min, rel=1e-12)


@pytest.mark.parametrize("name", ["demo.toml", "paper.toml"])
def test_example_configs_load_and_validate(name):
    config = load_config(EXAMPLES / name)
    assert config.specimen.n_particles > 0
    assert config.fluid.tau is not None or config.fluid.compressibility is not None


def test_paper_config_holds_table_1():
    config = load_config(EXAMPLES / "paper.toml")
    s, m = config.specimen, config.material
    assert (s.n_particles, s.min_diameter, s.max_diameter) == (9409, 0.71e-6, 1.42e-6)
    assert (m.normal_stiffness, m.shear_stiffness, m.restitution, m.friction) == (
        1.43e-2, 2.86e-3, 0.1, 0.5)
    assert (config.fluid.viscosity, config.fluid.density, config.fluid.dx) == (
        1.12e-3, 1000.0, 0.123e-6)


def test_an_output_dir_that_is_a_file_or_a_stress_in_kpa_is_refused():
    with pytest.raises(ConfigError, match=r"\[run\] output_dir = .*: cannot be used: .* is a "
                                          r"file"):
        config_from_dict({"run": {"output_dir": __file__}})
    # 100 kPa given for 100 Pa: contacts pressed 11 diameters deep by sigma_c L_z / K^n
    with pytest.raises(ConfigError, match=r"\[specimen\] confining_stress = 100000.0: would "
                                          r"press the contacts .* about 11 of a diameter"):
        config_from_dict({"specimen": {"confining_stress": 1e5}})
