"""The README's tables of the full protocol on scenes v7 are what the archived records give.

The archive, docs/results/taric-full-v7-2026-12-24.tar.gz, holds the run folder of the full
protocol (run.json, the episode sets, episodes.jsonl, timings.jsonl; no scene cache): 9000 units.
The README's Table I on scenes v7 adds the paper's Table I beside ours; the columns that are ours
are re-made here from the records alone, as are the counts of how the Wild units end, and the
archive is checked to be a complete run of the protocol's settings (generator v7, the default
profile, self-stop, 15 methods, 3 seeds of 100 episodes).
"""

from __future__ import annotations

import functools
import json
import tarfile
from pathlib import Path

from readme_text import readme_table
from taric.eval.report import aggregate, format_cell

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "taric-full-v7-2026-12-24.tar.gz"
RUN = "full-v7"
TITLE = "### The full protocol on the new task"
SEEDS = (0, 1, 2)
"""The seeds the README's table is made of (cells as ``taric report`` writes
them: the mean, and +- the sample std over the seeds when there are several)."""
ROWS = {  # the README's first column -> the method
    "navillm-style": "navillm-style",
    "streamvln-style": "streamvln-style",
    "ezreal-style": "ezreal-style",
    "ezreal-native": "ezreal-native",
    "genie-style": "genie-style",
    "nomad-style": "nomad-style",
    "nomad-native": "nomad-native",
    "TARIC, paper bootstrap": "taric-paper",
    "TARIC (ours: robust memory, evidence floor)": "taric",
    "TARIC without the floor (`taric-no-additions`)": "taric-no-additions",
    "w/o cue extraction": "taric-no-cue-extraction",
    "w/o 3D cue memory": "taric-2d-memory",
    "w/o trav. grounding": "taric-no-grounding",
    "oracle-route (reference)": "oracle-route",
    "taric-oracle-exploration (reference)": "taric-oracle-exploration",
}
# README columns that are ours: (column index, scene, metric)
COLUMNS = [
    (1, "wild", "sr"),
    (2, "wild", "sr_oracle"),
    (3, "wild", "spl"),
    (4, "wild", "cfsr@50"),
    (6, "suburban", "sr"),
]


@functools.cache
def _archive() -> tuple[list[dict], dict, list[str]]:
    """(records, run.json, member names) of the archive, read once for the module's tests."""
    with tarfile.open(ARCHIVE) as archive:
        names = archive.getnames()
        lines = archive.extractfile(f"{RUN}/episodes.jsonl")
        run = archive.extractfile(f"{RUN}/run.json")
        assert lines is not None and run is not None
        records = [json.loads(line) for line in lines.read().decode().splitlines()]
        return records, json.load(run), names


def test_the_archive_is_the_complete_protocol():
    records, run, names = _archive()
    assert f"{RUN}/episodes/wild-scout_mini.json" in names
    assert f"{RUN}/episodes/suburban-scout_mini.json" in names
    assert not any("/scenes" in name for name in names)
    identity = run["identity"]
    assert identity["scene"]["generator_version"] == 7
    assert identity["episode"]["stop_rule"] == "self"
    assert set(run["work"]["methods"]) == set(ROWS.values())
    assert run["work"]["n_episodes"] == 100
    assert run["work"]["seeds"] == list(SEEDS)
    keys = [(r["seed"], r["scene"], r["method"], r["episode"]) for r in records]
    assert len(keys) == len(set(keys)), "a unit is recorded twice"
    expected = {
        (s, c, m, e) for s in SEEDS for c in ("wild", "suburban") for m in ROWS.values() for e in range(100)
    }
    assert set(keys) == expected


def test_readme_table_is_remade_from_the_archived_records():
    records, _, _ = _archive()
    table = aggregate([r for r in records if r["seed"] in SEEDS], n_episodes=100)
    rows = readme_table(TITLE, "| method | Wild SR |")
    assert [row[0] for row in rows] == list(ROWS)
    for row in rows:
        method = ROWS[row[0]]
        for column, scene, metric in COLUMNS:
            entry = table[(scene, method)]
            assert entry["seeds"] == len(SEEDS) and entry["missing"] == 0, (method, scene, entry["seeds"])
            expected = format_cell(metric, entry[metric])  # "-": CFSR of a reference with no cue-free phase
            assert row[column] == expected, (row[0], scene, metric, row[column], expected)


OUTCOMES = ("success", "false-stop", "takeover", "stuck", "timeout")
"""The columns of the README's table of how the Wild units end (counts of the pooled units)."""


def test_readme_wild_outcome_counts_are_the_records():
    records, _, _ = _archive()
    rows = {
        row[0]: [int(c) for c in row[1:]] for row in readme_table(TITLE, "| method | success | false stop |")
    }
    assert list(rows) == list(ROWS)
    for label, method in ROWS.items():
        ends = [r["termination"] for r in records if r["scene"] == "wild" and r["method"] == method]
        assert rows[label] == [ends.count(name) for name in OUTCOMES], label
        assert sum(rows[label]) == 100 * len(SEEDS), label
