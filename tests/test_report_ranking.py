"""The per-robot ranking of report.md: order by steady-state error, competition ranks per column."""

from __future__ import annotations

from rptc_pin.analysis.report import render_report


def _run(label, rms, ts, energy, tv):
    return {
        "label": f"r-{label}",
        "robot": "r",
        "controller": "x",
        "rms_error_ss": rms,
        "settling_time": {"0.01": ts},
        "energy": energy,
        "torque_tv_rate_ss": tv,
        "iae": [0.1],
        "hf_power_share_ss": [0.5],
        "saturation_fraction": 0.0,
        "chatter_cutoff_hz": 50.0,
    }


def test_ranking_orders_by_error_and_ties_share_a_rank():
    runs = [
        _run("a", [3e-3], None, 5.0, [1.0]),
        _run("b", [1e-3, 2e-3], 0.5, 9.0, [3.0]),
        _run("c", [1e-2], None, 1.0, None),
    ]
    text = render_report({"config": {"name": "t"}, "runs": runs})
    section = text[text.index("Ranking (r)") :].split("\n\n")[1]  # the ranking table
    ranking = section.splitlines()[2:]
    assert [r.split("|")[1].strip() for r in ranking] == ["b", "a", "c"]
    cells = {r.split("|")[1].strip(): [c.strip() for c in r.split("|")[2:-1]] for r in ranking}
    # columns: rms, #, ts, #, IAE, energy, #, chatter, #, TV/s, HF, saturated
    assert [cells[k][1] for k in "bac"] == ["1", "2", "3"]
    assert [cells[k][3] for k in "bac"] == ["1", "2", "2"]  # a and c never settle: both rank 2
    assert [cells[k][6] for k in "bac"] == ["3", "2", "1"]
    assert [cells[k][8] for k in "bac"] == ["2", "1", "3"]  # no chattering value ranks last
