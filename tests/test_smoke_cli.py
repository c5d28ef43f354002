"""The CLI's bounds command end to end on the paper robot (numbers checked in test_bounds.py)."""

import json

from rptc_pin.cli import main


def test_bounds_json_has_the_documented_keys(capsys):
    assert main(["bounds", "paper_2dof", "--mass-scale", "0.8", "--json", "--samples", "2000"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("gamma1", "gamma2", "M0", "sigma", "samples", "q_gamma1", "q_gamma2"):
        assert key in d
    assert abs(d["M0"] - 2.0 / (d["gamma1"] + d["gamma2"])) < 1e-12
    assert abs(d["gamma1"] - 0.0883) < 5e-4 and abs(d["gamma2"] - 0.1970) < 5e-4


def test_the_package_exports_resolve_and_the_cli_module_imports_light():
    # every public name resolves on first use (rptc_pin/__init__.py imports them lazily) ...
    import subprocess
    import sys

    import rptc_pin

    assert set(rptc_pin.__all__) == set(rptc_pin._EXPORTS) | {"__version__"}
    for name in rptc_pin.__all__:
        assert getattr(rptc_pin, name) is not None, name
    from rptc_pin.sim.simulate import simulate

    assert rptc_pin.simulate is simulate and callable(rptc_pin.simulate)
    # ... and the console script's module does not load numba or Pinocchio before main() runs,
    # so that a Ctrl-C while they load reaches main()'s handler (one line, exit code 130)
    code = "import sys, rptc_pin.cli; print(sorted({'numba', 'pinocchio', 'numpy'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
