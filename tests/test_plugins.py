"""Plug-in controllers: a class outside the registry, named by a config, runs like a built-in.

The plug-in is the shipped example (examples/my_controller.py, configs/my_controller.toml).
References are independent runs of the same class: single runs (``run_one``) for batched runs
and for sweeps on other executors (whose workers re-import the class from the spec string);
records must be equal, arrays to 1e-10 (as tests/test_batch.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rptc_pin import sweep
from rptc_pin.errors import ConfigError
from rptc_pin.scenario.config import config_from_dict, load_config
from rptc_pin.scenario.runner import build_scenario, run_config, run_one

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "my_controller.toml"
EXAMPLE = ROOT / "examples" / "my_controller.py"
SPEC = f"{EXAMPLE}:BoundaryLayerSMC"
TOL = 1e-10
N, DURATION = 4, 1.0  # sweep samples, [s]


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG).with_duration(DURATION)


@pytest.fixture(scope="module")
def serial(cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("plugin") / "serial"
    return sweep(
        cfg,
        samples=N,
        out_dir=out,
        run_label="smc_bl",
        workers=1,
        batch=1,
        plots=False,
        progress=False,
        echo=lambda s: None,
    )


def _records(result):
    return [{k: v for k, v in r.items() if k != "sim_wall_s"} for r in result["samples"]]


def test_the_config_carries_the_resolved_spec_and_checks_params(cfg):
    run = cfg.runs[0]
    assert run.controller == SPEC  # relative to the config's folder, made absolute
    with pytest.raises(ConfigError, match=r"runs\[0\] \(smc_bl\): smc_bl: phi must be > 0, got -1") as info:
        config_from_dict({**_data(), "runs": [{"controller": SPEC, "params": {"phi": -1.0}}]})
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) kappa"):
        config_from_dict({**_data(), "runs": [{"controller": SPEC, "params": {"kappa": 1.0}}]})


def _data(**over):
    return {"robot": "paper_2dof", "duration": 0.2, "t_ss": 0.1, "trajectory": {"kind": "paper_exp"}, **over}


def test_run_writes_metrics_logs_and_report(tmp_path, capsys):
    from rptc_pin.cli import main

    out = tmp_path / "run"
    assert main(["run", str(CONFIG), "--out", str(out), "--duration", "2", "--no-plots"]) == 0
    met = json.loads((out / "metrics.json").read_text())
    smc = next(r for r in met["runs"] if r["label"] == "smc_bl")
    assert smc["controller"] == "smc_bl" and not smc["diverged"]
    assert smc["Tc"] is None and smc["settled_by_Tc"] == {"0.01": None, "0.001": None}
    assert met["config"]["runs"][0]["controller"] == SPEC
    assert "| smc_bl | smc_bl |" in (out / "report.md").read_text()
    # playback reads the plug-in's log like any other
    from rptc_pin.playback import export_html

    html = export_html(out, runs=["smc_bl"], out=tmp_path / "p.html")
    assert html.stat().st_size > 10_000


def test_batched_equals_single_runs(cfg):
    from rptc_pin.scenario.runner import run_batch

    sc = build_scenario(cfg, cfg.robots[0])
    run = cfg.runs[0]
    rng = np.random.default_rng(3)
    q0s, v0s = rng.uniform(-2.0, 2.0, (3, 2)), rng.uniform(-0.5, 0.5, (3, 2))
    logs = run_batch(cfg, run, sc, q0s=q0s, v0s=v0s, labels=["a", "b", "c"], duration=0.5, num_threads=1)
    for log, q0, v0, lab in zip(logs, q0s, v0s, "abc", strict=True):
        single = run_one(cfg, run, sc, label=lab, q0=q0, v0=v0, duration=0.5)
        for name in ("t", "q", "v", "u", "u_cmd", "d"):
            np.testing.assert_allclose(getattr(log, name), getattr(single, name), rtol=0, atol=TOL, err_msg=name)
        assert log.meta["controller"] == "smc_bl" and log.meta["controller_spec"] == SPEC


def test_process_pool_sweep_reimports_the_plugin(cfg, serial, tmp_path):
    result = sweep(
        cfg,
        samples=N,
        out_dir=tmp_path / "pool",
        run_label="smc_bl",
        workers=2,
        batch=2,
        plots=False,
        progress=False,
        echo=lambda s: None,
    )
    assert result["timing"]["executor"] == "ProcessPoolExecutor(2)"
    assert _records(result) == _records(serial)
    assert result["Tc"] is None and result["fraction_settled_by_Tc"] == {"0.01": None, "0.001": None}


@pytest.mark.slow
def test_dask_sweep_reimports_the_plugin(cfg, serial, tmp_path):
    import distributed

    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        result = sweep(
            cfg,
            samples=N,
            out_dir=tmp_path / "dask",
            run_label="smc_bl",
            executor=client.get_executor(),
            plots=False,
            progress=False,
            echo=lambda s: None,
        )
    assert _records(result) == _records(serial)


def test_a_module_spec_is_imported_from_the_path(tmp_path, monkeypatch):
    (tmp_path / "my_laws").mkdir()
    (tmp_path / "my_laws" / "__init__.py").write_text("")
    (tmp_path / "my_laws" / "smc.py").write_text(EXAMPLE.read_text())
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = config_from_dict(_data(runs=[{"controller": "my_laws.smc:BoundaryLayerSMC", "params": {"k": 100.0}}]))
    assert cfg.runs[0].controller == "my_laws.smc:BoundaryLayerSMC" and cfg.runs[0].label == "smc_bl"
    res = run_config(cfg, tmp_path / "out", plots=False, echo=lambda s: None)
    assert res["runs"][0]["controller"] == "smc_bl" and res["runs"][0]["steps"] == 200


_NOT_A_CONTROLLER = "class Law:\n    name = 'x'\n"
_ABSTRACT = (
    "import dataclasses\nfrom rptc_pin.controllers import Controller, Params\n"
    "@dataclasses.dataclass(frozen=True, kw_only=True)\nclass P(Params):\n    pass\n"
    "class Law(Controller):\n    name = 'x'\n    Params = P\n"
)
_NO_PARAMS = (
    "from rptc_pin.controllers import Controller\n"
    "class Law(Controller):\n    name = 'x'\n    Params = dict\n"
    "    def compute_torque(self, t, q, v, ref):\n        return 0 * q\n"
)


@pytest.mark.parametrize(
    "source, spec, message",
    [
        (None, "no_such_pkg.laws:Law", r"controller 'no_such_pkg.laws:Law': cannot import 'no_such_pkg.laws'"),
        (None, "missing.py:Law", r"controller '.*missing.py:Law': file '.*missing.py' does not exist"),
        (None, "laws.py", r"unknown controller 'laws.py'"),
        (None, "laws.py:1x", r"expected 'package.module:ClassName' or 'path/to/file.py:ClassName'"),
        ("x = 1\n", "laws.py:Law", r"'.*laws.py' has no attribute 'Law'"),
        ("import no_such_module_here\n", "laws.py:Law", r"importing '.*laws.py' failed: ModuleNotFoundError"),
        ("def broken(:\n", "laws.py:Law", r"importing '.*laws.py' failed: SyntaxError"),
        (_NOT_A_CONTROLLER, "laws.py:Law", r"not a subclass of rptc_pin.controllers.Controller"),
        (_ABSTRACT, "laws.py:Law", r"does not implement compute_torque"),
        (_NO_PARAMS, "laws.py:Law", r"Params must be a dataclass subclassing rptc_pin.controllers.Params"),
    ],
)
def test_a_bad_plugin_is_a_one_line_config_error(tmp_path, source, spec, message):
    if source is not None:
        (tmp_path / "laws.py").write_text(source)
    with pytest.raises(ConfigError, match=message) as info:
        config_from_dict(_data(runs=[{"controller": spec}]), base=tmp_path)
    assert "\n" not in str(info.value) and str(info.value).startswith("runs[0]: ")


def test_cli_bad_plugin_is_one_line_exit_2(tmp_path, capsys):
    from rptc_pin.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "paper_2dof"\n[[runs]]\ncontroller = "nowhere.py:Law"\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"rptc-pin: error: runs[0]: controller '{tmp_path / 'nowhere.py'}:Law': "
        f"file '{tmp_path / 'nowhere.py'}' does not exist"
    ]
    assert not (tmp_path / "out").exists()


def test_a_controller_is_given_typed_nominal_objects_only(cfg):
    """What a plug-in's __init__ receives: the nominal model, InertiaBounds of it (nothing of the
    true plant), the effort limits; anything else is refused when the context is made."""
    from rptc_pin.controllers import ControllerContext
    from rptc_pin.design.bounds import InertiaBounds
    from rptc_pin.scenario.runner import build_controller

    sc = build_scenario(cfg, cfg.robots[0])
    ctrl, _ = build_controller(cfg.runs[0], sc)
    assert ctrl.context.nominal is sc.pair.nominal and isinstance(ctrl.context.bounds, InertiaBounds)
    assert not any(hasattr(ctrl.context.bounds, k) for k in ("E_max_true", "q_E_max", "assumption_holds"))
    with pytest.raises(TypeError, match="bounds must be InertiaBounds or None"):
        ControllerContext(nominal=sc.pair.nominal, bounds=sc.bounds.to_dict())
    with pytest.raises(TypeError, match="nominal must be a pinocchio.Model"):
        ControllerContext(nominal=sc.pair)
