"""Regression: the paper configs' metrics and raw log samples stay what they were.

``tests/data/paper_reference.json`` was written by the code *before* the closed loop was
optimised (``python tests/test_regression_paper.py`` regenerates it — do that only when a result
is meant to change, and say why in the commit). The runs go through the same path as
``rptc-pin run`` (:func:`rptc_pin.scenario.runner.build_scenario`, :func:`~rptc_pin.scenario.runner.run_one`,
:func:`~rptc_pin.analysis.metrics.compute_metrics`), at the configs' full 10 s.

A run whose controller is not registered (yet) in :data:`rptc_pin.controllers.CONTROLLERS` is
left out of the reference when it is generated; one present in the reference but no longer
registered fails the test.

Tolerance: 1e-9 relative, or 1e-9 absolute for values below 1 in magnitude (errors near 0), for
every metric and for the samples at t = 2, 5, 10 s. The samples at t = 0.5 s lie in the reaching
phase, where the closed loop amplifies rounding: with the *original* code, scaling q0 of
``paper_fig11`` case5 by (1 + 1e-15) moves u(0.5 s) by 1e-3 N·m (7e-6 relative) and by
(1 + 1e-13) by 2e-2 N·m, while u(2 s) moves by 5e-12 and 1e-10 N·m. Any change of rounding (a
different summation order, libm's tanh for numpy's) shows there first, so those samples are
held to TOL_REACHING = 1e-3 relative: still a check of the law, not of the last bits.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from rptc_pin.analysis.metrics import compute_metrics
from rptc_pin.controllers import CONTROLLERS
from rptc_pin.scenario.config import config_from_dict
from rptc_pin.scenario.runner import build_scenario, run_one

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).with_name("data") / "paper_reference.json"
CONFIGS = ("paper_fig2_5", "paper_fig6_8", "paper_fig9_10", "paper_fig11")
SAMPLE_TIMES = (0.5, 2.0, 5.0, 10.0)  # [s] raw log samples stored per run
SAMPLED = ("q", "v", "u", "u_cmd")  # log arrays sampled, plus every extra (χ, w, …)
IGNORED = ("sim_wall_s",)  # metrics that are measurements, not results
# metrics added after the reference was written: not in it (their values: tests/test_metrics.py)
ADDED = ("chatter_ss", "final_abs_error", "joint_names", "limits", "plant", "saturation_by", "verdict")
TOL = 1e-9
TOL_REACHING = 1e-3  # samples before every run has settled (t = 0.5 s), see the module docstring
REACHING_SAMPLES = ("0.5",)


def _config(name: str, labels: set[str] | None = None):
    """The config ``name`` restricted to registered controllers (and to ``labels`` if given)."""
    data = tomllib.loads((ROOT / "configs" / f"{name}.toml").read_text(encoding="utf-8"))
    data["runs"] = [
        r for r in data["runs"] if r["controller"] in CONTROLLERS and (labels is None or r["label"] in labels)
    ]
    if not data["runs"]:
        return None
    return config_from_dict(data, name=name, source=f"configs/{name}.toml", base=ROOT / "configs")


def compute(name: str, labels: set[str] | None = None) -> dict[str, dict[str, Any]]:
    """Metrics and raw samples of every (registered) run of config ``name``, by label."""
    cfg = _config(name, labels)
    if cfg is None:
        return {}
    assert len(cfg.robots) == 1
    sc = build_scenario(cfg, cfg.robots[0])
    out: dict[str, dict[str, Any]] = {}
    for run in cfg.runs:
        log = run_one(cfg, run, sc, label=run.label)
        met = {k: v for k, v in compute_metrics(log, cfg.t_ss).items() if k not in IGNORED + ADDED}
        samples: dict[str, dict[str, list[float]]] = {}
        for ts in SAMPLE_TIMES:
            k = int(round(ts / cfg.dt))
            if k >= len(log.t):
                continue
            arrays = {key: getattr(log, key) for key in SAMPLED} | dict(log.extras)
            samples[f"{ts:g}"] = {key: arr[k].tolist() for key, arr in arrays.items()}
        out[run.label] = {"controller": run.controller, "metrics": met, "samples": samples}
    return out


def _close(a: Any, b: Any, path: str, bad: list[str], tol: float = TOL) -> None:
    if isinstance(b, dict):
        if not isinstance(a, dict) or set(a) != set(b):
            bad.append(f"{path}: keys {sorted(a) if isinstance(a, dict) else a!r} != {sorted(b)}")
            return
        for k in b:
            t = TOL_REACHING if path.endswith(".samples") and k in REACHING_SAMPLES else tol
            _close(a[k], b[k], f"{path}.{k}", bad, t)
    elif isinstance(b, list):
        if not isinstance(a, list) or len(a) != len(b):
            bad.append(f"{path}: {a!r} != {b!r}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]", bad, tol)
    elif isinstance(b, float) and not isinstance(a, bool) and isinstance(a, (int, float)):
        if not (math.isfinite(a) and abs(a - b) <= tol * max(1.0, abs(b))):
            bad.append(f"{path}: {a!r} != {b!r} (diff {abs(a - b):.3g})")
    elif a != b:
        bad.append(f"{path}: {a!r} != {b!r}")


def _reference() -> dict[str, Any]:
    return json.loads(REFERENCE.read_text(encoding="utf-8"))


@pytest.mark.slow
@pytest.mark.parametrize("name", CONFIGS)
def test_paper_config_matches_reference(name):
    ref = _reference()["configs"].get(name, {})
    if not ref:
        pytest.skip(f"{name}: no reference runs stored (controllers not registered when generated)")
    missing = sorted({r["controller"] for r in ref.values()} - set(CONTROLLERS))
    assert not missing, f"{name}: reference runs need controllers no longer registered: {missing}"
    got = compute(name, set(ref))
    bad: list[str] = []
    _close(got, ref, name, bad)
    assert not bad, f"{len(bad)} value(s) changed:\n" + "\n".join(bad[:20])


def test_reference_covers_the_rptc_runs():
    """Every RPTC run of the paper configs is in the reference (the others once registered)."""
    ref = _reference()["configs"]
    assert sum(len(ref.get(name, {})) for name in CONFIGS) >= 11
    for runs in ref.values():
        for entry in runs.values():
            assert entry["metrics"]["steps"] is not None
            if not entry["metrics"]["diverged"]:
                assert set(entry["samples"]) == {f"{t:g}" for t in SAMPLE_TIMES}
                assert np.all(np.isfinite(entry["samples"]["10"]["q"]))


def main(argv: list[str]) -> int:
    """Regenerate the reference: ``python tests/test_regression_paper.py [config …]``.

    Named configs are recomputed and merged into the existing file; no argument recomputes all.
    """
    names = argv or list(CONFIGS)
    ref = _reference() if REFERENCE.exists() else {"configs": {}}
    ref["note"] = (
        "Per-run metrics (without sim_wall_s) and raw log samples of the paper configs, "
        "written by tests/test_regression_paper.py; runs with unregistered controllers omitted."
    )
    ref["sample_times"] = list(SAMPLE_TIMES)
    for name in names:
        ref["configs"][name] = compute(name)
        print(f"{name}: {', '.join(ref['configs'][name]) or '(no registered runs)'}", file=sys.stderr)
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    REFERENCE.write_text(json.dumps(ref, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
