"""The README's interim table of the full protocol on scenes v7 is what the archived records give.

The archive, docs/results/in-progress/taric-full-v7.tar.gz, holds the run folder of the full
protocol as far as it has gone (run.json, the episode sets, episodes.jsonl, timings.jsonl; no
scene cache). The README's interim table (seeds 0 and 1) adds the paper's Table I beside ours;
the columns that are ours are re-made here from the records alone, and the archive is checked to
be a resumable run of the protocol's settings (generator v7, the default profile, self-stop, 15
methods, 100 episodes).
"""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

from readme_text import readme_section
from taric.eval.report import aggregate, format_cell

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "in-progress" / "taric-full-v7.tar.gz"
RUN = "full-v7"
TITLE = "### The full protocol on the new task"
SEEDS = (0, 1)
"""The complete seeds the README's interim table is made of (cells as ``taric report`` writes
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


def _archive() -> tuple[list[dict], dict, list[str]]:
    with tarfile.open(ARCHIVE) as archive:
        names = archive.getnames()
        lines = archive.extractfile(f"{RUN}/episodes.jsonl")
        run = archive.extractfile(f"{RUN}/run.json")
        assert lines is not None and run is not None
        records = [json.loads(line) for line in lines.read().decode().splitlines()]
        return records, json.load(run), names


def _table() -> list[list[str]]:
    section = readme_section(TITLE)
    start = section.index("| method | Wild SR |")
    rows = []
    for line in section[start:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def test_the_archive_is_a_resumable_run_of_the_protocol():
    records, run, names = _archive()
    assert f"{RUN}/episodes/wild-scout_mini.json" in names
    assert f"{RUN}/episodes/suburban-scout_mini.json" in names
    assert not any("/scenes" in name for name in names)
    identity = run["identity"]
    assert identity["scene"]["generator_version"] == 7
    assert identity["episode"]["stop_rule"] == "self"
    assert set(run["work"]["methods"]) == set(ROWS.values())
    assert run["work"]["n_episodes"] == 100
    keys = [(r["seed"], r["scene"], r["method"], r["episode"]) for r in records]
    assert len(keys) == len(set(keys)), "a unit is recorded twice"


def test_readme_interim_table_is_remade_from_the_archived_records():
    records, _, _ = _archive()
    table = aggregate([r for r in records if r["seed"] in SEEDS], n_episodes=100)
    rows = _table()
    assert [row[0] for row in rows] == list(ROWS)
    for row in rows:
        method = ROWS[row[0]]
        for column, scene, metric in COLUMNS:
            entry = table[(scene, method)]
            assert entry["seeds"] == len(SEEDS) and entry["missing"] == 0, (method, scene, entry["seeds"])
            expected = format_cell(metric, entry[metric])  # "-": CFSR of a reference with no cue-free phase
            assert row[column] == expected, (row[0], scene, metric, row[column], expected)
