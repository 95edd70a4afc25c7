"""The README's reduced-protocol table is what the archived runs hold.

The archive, docs/results/taric-reduced-v7-2026-12-19.tar.gz, keeps the three run folders of
2026-12-19 on the v7 scenes (run.json, the episode sets, episodes.jsonl, timings.jsonl and the
report's tables);
every success rate of the README's table "Reduced protocol on the new task" is recomputed from the
records here.
"""

from __future__ import annotations

import json
import re
import tarfile
from collections import defaultdict
from pathlib import Path

import pytest

from readme_text import readme_section

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "taric-reduced-v7-2026-12-19.tar.gz"
PROFILES = ("qwen3-vl-4b", "gpt-4o", "harsh")


@pytest.fixture(scope="module")
def success_rates() -> dict[tuple[str, str, str], float]:
    """{(profile, scene, method): SR in %} of the archived runs."""
    rates = {}
    with tarfile.open(ARCHIVE) as archive:
        for profile in PROFILES:
            run = archive.extractfile(f"reduced-{profile}/run.json")
            assert run is not None
            assert json.load(run)["identity"]["scene"]["generator_version"] == 7, profile
            member = archive.extractfile(f"reduced-{profile}/episodes.jsonl")
            assert member is not None
            wins: dict[tuple[str, str], list[bool]] = defaultdict(list)
            for line in member.read().decode().splitlines():
                record = json.loads(line)
                assert record["seed"] == 0 and record["platform"] == "scout_mini"
                wins[(record["scene"], record["method"])].append(bool(record["success"]))
            for (scene, method), outcomes in wins.items():
                assert len(outcomes) == 30, (profile, scene, method)
                rates[(profile, scene, method)] = 100.0 * sum(outcomes) / len(outcomes)
    return rates


def readme_rows() -> dict[str, list[str]]:
    section = readme_section("### Reduced protocol on the new task")
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] not in ("method", "---"):
            rows[cells[0]] = cells[1:]
    return rows


NAMES = {
    "navillm-style": "navillm-style",
    "streamvln-style": "streamvln-style",
    "ezreal-style": "ezreal-style",
    "genie-style": "genie-style",
    "nomad-style": "nomad-style",
    "TARIC, paper bootstrap": "taric-paper",
    "TARIC": "taric",
    "oracle-route (reference)": "oracle-route",
    "taric-oracle-exploration (reference)": "taric-oracle-exploration",
}


def test_the_readme_table_is_the_archived_runs(success_rates) -> None:
    rows = readme_rows()
    assert set(rows) == set(NAMES)
    for label, method in NAMES.items():
        wild = rows[label][:3]
        for profile, cell in zip(PROFILES, wild, strict=True):
            if cell:
                assert float(cell) == pytest.approx(success_rates[(profile, "wild", method)], abs=0.05), label
            else:
                assert (profile, "wild", method) not in success_rates, (label, profile)
        suburban = float(re.match(r"[\d.]+", rows[label][3]).group())
        for profile in PROFILES:
            if (profile, "suburban", method) in success_rates:
                assert success_rates[(profile, "suburban", method)] == pytest.approx(suburban), label
