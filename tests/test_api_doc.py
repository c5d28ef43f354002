"""docs/api.md's example (the gain search and its sweep) runs as written."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_api_example_runs(tmp_path, monkeypatch, capsys):
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "docs/api.md", "exec"), {"__name__": "api_example"})
    out = capsys.readouterr().out
    assert (
        sum(line.startswith("kp ") for line in out.splitlines()) == 6
        and "best: kp = " in out
        and "settled (1e-2 rad):" in out
    )
    assert (tmp_path / "results" / "api-ctc-sweep" / "sweep.json").exists()
