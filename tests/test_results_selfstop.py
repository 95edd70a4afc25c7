"""The README's self-stop table is what ``taric report`` makes of the archived run's records.

The archive, docs/results/taric-selfstop-2026-12-20.tar.gz, keeps the run folder of the reduced
protocol of 2026-12-20 (run.json, the episode sets, episodes.jsonl, timings.jsonl and the report's
tables): every method stopping itself, SR beside the oracle-stop SR. The table is re-made from the
records alone (``aggregate`` and ``main_table``: no scene is needed).
"""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

from readme_text import readme_section
from taric.eval.report import aggregate, main_table

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "taric-selfstop-2026-12-20.tar.gz"
RUN = "taric-selfstop-2026-12-20"


def test_readme_self_stop_table_is_remade_from_the_archived_records():
    with tarfile.open(ARCHIVE) as archive:
        member = archive.extractfile(f"{RUN}/episodes.jsonl")
        assert member is not None
        records = [json.loads(line) for line in member.read().decode().splitlines()]
        run = archive.extractfile(f"{RUN}/run.json")
        assert run is not None
        identity = json.load(run)["identity"]
    assert identity["scene"]["generator_version"] == 7
    assert len(records) == 660 and {r["stop_rule"] for r in records} == {"self"}
    assert all(r["seed"] == 0 and r["platform"] == "scout_mini" for r in records)
    markdown, _ = main_table(aggregate(records, n_episodes=30), ["wild", "suburban"])
    section = readme_section("### Self-stop and the rebuilt baselines")
    assert markdown.strip() in section, "README's self-stop table differs from the archived run's"
    # a self-stop success is an oracle-stop success of the same trajectory, never the other way
    assert all(r["oracle_success"] for r in records if r["success"])
