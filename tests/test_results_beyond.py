"""The README's "beyond the paper" tables are what the report makes of the archived runs' records.

The archive, docs/results/taric-beyond-2026-12-20.tar.gz, keeps four run folders of the reduced
protocol (seed 0, 30 episodes per scene, scenes v7, the qwen3-vl-4b profile, self-stop; run.json,
the episode sets, episodes.jsonl, timings.jsonl): ``beyond1`` (the paper's method with each addition
alone, ``taric``, and ``taric-2d-memory`` and ``ezreal-style``, without drift), ``beyond2`` (each
addition alone on ``taric``, and all of them on either), ``drift1`` (the drift setting, ``--drift
typical``, for five of them) and ``drift2`` (``taric+floor``, today's ``taric``, under drift). In
these runs ``taric`` had every addition off; its default has had the evidence floor since. The
tables are re-made from the records alone (``aggregate``, ``beyond_table``, ``paired_table``: no
scene is needed).
"""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

from readme_text import readme_section
from taric.eval.report import aggregate, beyond_table, paired_table

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "taric-beyond-2026-12-20.tar.gz"
RUN = "taric-beyond-2026-12-20"
SCENES = ["wild", "suburban"]
DRIFT_METHODS = [
    "taric+floor",
    "taric",
    "taric-paper",
    "taric-2d-memory",
    "ezreal-style",
    "taric-paper+drift-aware",
]
DRIFT_LABELS = {
    "taric+floor": "TARIC (ours, today's default: + evidence floor)",
    "taric": "TARIC (ours) as run, no additions",
}


def _read(archive: tarfile.TarFile, run: str) -> tuple[list[dict], dict]:
    member = archive.extractfile(f"{RUN}/{run}/episodes.jsonl")
    assert member is not None
    records = [json.loads(line) for line in member.read().decode().splitlines()]
    meta = archive.extractfile(f"{RUN}/{run}/run.json")
    assert meta is not None
    return records, json.load(meta)


def test_readme_beyond_tables_are_remade_from_the_archived_records():
    with tarfile.open(ARCHIVE) as archive:
        beyond1, run1 = _read(archive, "beyond1")
        beyond2, run2 = _read(archive, "beyond2")
        drift, run3 = _read(archive, "drift1")
        drift_floor, run4 = _read(archive, "drift2")
    for run in (run1, run2, run3, run4):
        assert run["identity"]["scene"]["generator_version"] == 7
    assert run3["identity"]["episode"]["drift"] == {"yaw_rw_rad_per_sqrt_m": 0.002, "scale_error": 0.01}
    assert run1["identity"]["episode"]["drift"] == {"yaw_rw_rad_per_sqrt_m": 0.0, "scale_error": 0.0}
    assert run4["identity"]["episode"]["drift"] == run3["identity"]["episode"]["drift"]
    assert (len(beyond1), len(beyond2), len(drift), len(drift_floor)) == (540, 420, 300, 60)
    records = beyond1 + beyond2
    assert all(r["seed"] == 0 and r["stop_rule"] == "self" for r in records + drift + drift_floor)
    section = readme_section("### Beyond the paper")
    table = beyond_table(aggregate(records, n_episodes=30), records, SCENES)
    assert table.strip() in section, "README's beyond-the-paper table differs from the archived runs'"
    paired = paired_table(
        [("no drift", records), ("drift", drift + drift_floor)], DRIFT_METHODS, SCENES, DRIFT_LABELS
    )
    assert paired.strip() in section, "README's drift table differs from the archived runs'"
