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
