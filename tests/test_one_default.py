"""One set of defaults per law: the default run's law is the class's, so a config that names the
controller alone runs exactly the law of ``rptc-pin run ROBOT``."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.controllers.base import joint_vector
from rptc_pin.errors import ConfigError
from rptc_pin.scenario.config import config_from_dict
from rptc_pin.scenario.runner import DEFAULT_RUNS, build_controller, build_scenario, default_config


@pytest.mark.parametrize("law", ["rptc_acc", "rptc"])
def test_a_config_naming_the_law_alone_gets_the_default_runs_law(law):
    default = default_config("paper_2dof", duration=1.0)
    run = next(r for r in default.runs if r.controller == law)
    mine = config_from_dict({"robot": "paper_2dof", "runs": [{"label": "mine", "controller": law}]}, name="mine")
    sc = build_scenario(default, default.robots[0])
    a, meta_a = build_controller(run, sc)
    b, meta_b = build_controller(mine.runs[0], sc)
    assert a.params == b.params and meta_a["params"] == meta_b["params"] == {}
    if law == "rptc_acc":  # the compiled law's whole parameter vector, bit for bit
        assert np.array_equal(a._P, b._P)
        assert a.params.surface_speed == "auto" and a.params.lam == 200.0


def test_the_default_run_states_no_rptc_parameters_of_its_own():
    for spec in DEFAULT_RUNS:
        if spec["controller"].startswith("rptc"):
            assert not spec.get("params"), spec


def test_surface_speed_none_is_the_uncapped_surface():
    default = default_config("paper_2dof", duration=1.0)
    sc = build_scenario(default, default.robots[0])
    spec = {"label": "free", "controller": "rptc_acc", "params": {"surface_speed": "none"}}
    cfg = config_from_dict({"robot": "paper_2dof", "runs": [spec]}, name="free")
    ctrl, _ = build_controller(cfg.runs[0], sc)
    assert np.all(np.isinf(ctrl.e_max))


@pytest.mark.parametrize("value", [True, [1.0, False], np.array([True, True])])
def test_a_boolean_is_not_a_gain(value):
    with pytest.raises(ConfigError, match="must be a number"):
        joint_vector(value, 2, "rptc_acc: lam")
