"""The ``taric`` command line."""

import re

from taric.cli import main


def test_cli_demo_runs_a_simulated_episode(capsys, tmp_path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--quiet", "--time-budget-s", "20", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "wild episode 0" in printed and "figure:" in printed
    assert re.search(r"\b(2[01]|1\d|\d) s simulated", printed)  # the budget was applied
    assert (out / "demo.png").stat().st_size > 10_000
