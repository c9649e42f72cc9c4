"""One default per setting (ctr_core.settings): the env, the simulation, the controllers, the
training configs, the nodes' parameters and ctr_stack.yaml agree, and the ROS descriptors carry
each setting's bounds."""

from __future__ import annotations

import inspect
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import ctr_core
from ctr_core.baseline import JacobianController
from ctr_core.env import CTRReachEnv
from ctr_core.parameters import ParameterError
from ctr_core.settings import (ENV, JACOBIAN, POLICY_RUNTIME, SENSOR_NOISE, STEP_LIMITS, Schema,
                               Setting)
from ctr_core.simulation import SensorNoise, StepLimits
from ctr_policy_node.policy_node import PARAMETERS as POLICY_NODE
from ctr_ros_util.parameters import descriptor, from_ros, ros_default
from ctr_sim_node.sim_node import PARAMETERS as SIM_NODE
from ctr_trajectory_node.trajectory_node import PARAMETERS as TRAJECTORY_NODE

from ctr_training.config import TrainingConfig, load_config

ROOT = Path(__file__).resolve().parents[1]

NODES = {"ctr_sim_node": SIM_NODE, "ctr_policy_node": POLICY_NODE,
         "ctr_trajectory_node": TRAJECTORY_NODE}


def _keyword_defaults(function) -> dict:
    return {name: parameter.default
            for name, parameter in inspect.signature(function).parameters.items()
            if parameter.default is not inspect.Parameter.empty}


def _same(a, b) -> bool:
    return np.array_equal(a, b) if isinstance(a, (tuple, list, np.ndarray)) else a == b


def test_the_library_layers_take_their_defaults_from_the_schema() -> None:
    env = _keyword_defaults(CTRReachEnv.__init__)
    assert {name: env[name] for name in ENV.names} == ENV.defaults()
    assert StepLimits() == StepLimits(**STEP_LIMITS.defaults()) and StepLimits().substeps == 10
    kinds = ("rotation", "extension", "tracking")
    assert SensorNoise.paper() == SensorNoise(
        *(SENSOR_NOISE[f"{kind}_noise_std"].default for kind in kinds))
    assert _keyword_defaults(JacobianController.__init__) == {"limits": None,
                                                              **JACOBIAN.defaults()}
    controller = JacobianController(ctr_core.load_robot())
    assert (controller.gain, controller.limits) == (JACOBIAN["gain"].default, StepLimits())
    unwrapped = CTRReachEnv()
    assert unwrapped.limits == StepLimits() and not unwrapped.noise.enabled


def test_a_config_without_an_env_section_trains_the_schema_defaults(tmp_path: Path) -> None:
    assert TrainingConfig(name="defaults").env == ENV.defaults()
    path = tmp_path / "bare.yaml"
    path.write_text("name: bare\n")
    assert load_config(path).env == ENV.defaults()
    for config in sorted((ROOT / "training" / "configs").glob("*/*.yaml")):
        assert set(load_config(config).env) == set(ENV.names), config.name


def test_the_nodes_share_the_settings_of_the_library() -> None:
    for schema, nodes in ((STEP_LIMITS, (SIM_NODE, POLICY_NODE)), (SENSOR_NOISE, (SIM_NODE,)),
                          (JACOBIAN, (POLICY_NODE,)), (POLICY_RUNTIME, (POLICY_NODE,))):
        for node in nodes:
            for setting in schema:
                declared = node[setting.name]
                assert (declared.default, declared.unit, declared.minimum, declared.maximum,
                        declared.strict, declared.kind) == (
                    setting.default, setting.unit, setting.minimum, setting.maximum,
                    setting.strict, setting.kind), (node.title, setting.name)


@pytest.mark.parametrize("node", sorted(NODES))
def test_ctr_stack_yaml_sets_every_parameter_to_its_default(node: str) -> None:
    stack = yaml.safe_load((ROOT / "src" / "ctr_bringup" / "config" /
                            "ctr_stack.yaml").read_text())
    values = stack[node]["ros__parameters"]
    schema = NODES[node]
    assert sorted(values) == sorted(schema.names)  # every parameter, and only those
    for name, value in values.items():
        assert _same(from_ros(schema[name], value), schema[name].default), \
            f"{node}: {name}: {value!r} in ctr_stack.yaml, default {schema[name].default!r}"


def test_a_setting_checks_type_and_bounds_and_names_itself() -> None:
    step = STEP_LIMITS["max_extension_step"]
    assert step.check(1) == 1.0 and isinstance(step.check(1), float)
    for bad in (0.0, -1e-3, math.nan, math.inf, "0.001", True, None):
        with pytest.raises(ParameterError, match="max_extension_step"):
            step.check(bad)
    for bad in (0, 2.5, "10", True):
        with pytest.raises(ParameterError, match="substeps"):
            STEP_LIMITS["substeps"].check(bad)
    with pytest.raises(ParameterError, match="gain must be <= 1"):
        JACOBIAN["gain"].check(1.5)
    with pytest.raises(ParameterError, match=r"unknown setting\(s\) \['substep'\]"):
        ENV.check({"substep": 10})
    with pytest.raises(ParameterError, match="tracking_noise_std"):
        ENV.check({"noise": {"tracking": -1.0}})
    with pytest.raises(ParameterError, match="unknown noise field"):
        ENV.check({"noise": {"optical": 1e-3}})
    with pytest.raises(ParameterError, match="representation must be one of"):
        ENV.check({"representation": "allocentric"})
    with pytest.raises(ValueError, match="default"):  # a default outside its own bounds
        Setting("rate", 0.0, "a rate", "Hz", 0.0, strict=True)
    with pytest.raises(ValueError, match="named twice"):
        Schema("twice", STEP_LIMITS, STEP_LIMITS["substeps"])


def test_descriptors_carry_unit_bounds_and_range() -> None:
    step = descriptor(STEP_LIMITS["max_extension_step"])
    assert step.read_only and step.dynamic_typing
    assert step.description.endswith("(m; > 0)") and step.additional_constraints == "> 0"
    assert (step.floating_point_range[0].from_value, step.floating_point_range[0].to_value) == \
        (0.0, sys.float_info.max)
    substeps = descriptor(STEP_LIMITS["substeps"])
    assert substeps.integer_range[0].from_value == 1 and not substeps.floating_point_range
    gain = descriptor(JACOBIAN["gain"])
    assert (gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value) == \
        (0.0, 1.0)
    controller = descriptor(POLICY_NODE["controller"])
    assert controller.additional_constraints == "one of policy | jacobian"
    assert not controller.floating_point_range and not controller.integer_range
    assert ros_default(POLICY_RUNTIME["goal_distance_limit"]) == ""  # None: the policy's own


def test_the_settings_page_is_generated_from_the_schema() -> None:
    from ctr_core.settings import markdown

    assert (ROOT / "docs" / "settings.md").read_text() == markdown(), \
        "docs/settings.md is stale: .venv/bin/python -m ctr_core.settings > docs/settings.md"
