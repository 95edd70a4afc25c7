"""The README's table of the methods' order at the other perception profiles is what the records give.

The reduced protocol of issue 13 (30 episodes per scene, run seed 0) ran at the other profiles on
the episode sets of the full protocol on scenes v7; its run folders (run.json, the episode sets,
episodes.jsonl, timings.jsonl), one per profile of PROFILES after the first, are archived in
ARCHIVE. The ``qwen3-vl-4b`` column is the full protocol's own units on the same episodes (run
seed 0, episodes 0-29), read from the full run's archive: the same units, so they are not run
twice. Every SR of the README's table and the Kendall tau it gives between the profiles' Wild
orders are re-made here.
"""

from __future__ import annotations

import json
import re
import tarfile
from pathlib import Path

import pytest
from scipy.stats import kendalltau

import test_results_full_v7 as full_v7
from readme_text import readme_section, readme_table
from taric.eval.report import aggregate, format_cell

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "docs" / "results" / "taric-profiles-v7-2026-12-24.tar.gz"
FULL_ARCHIVE = full_v7.ARCHIVE
TITLE = "### The methods' order at the other perception profiles"
PROFILES = ("qwen3-vl-4b", "gpt-4o", "harsh")
"""The README's columns per scene."""
EPISODES = 30
ROWS = {
    label: method
    for label, method in full_v7.ROWS.items()
    if method not in ("oracle-route", "taric-no-additions")
}
"""The README's first column -> the method: the full protocol's rows, less the reference that uses
no perception and the variant that is no protocol method."""
RANKED = [m for m in ROWS.values() if m != "taric-oracle-exploration"]
"""The methods whose Wild order is compared across the profiles (the reference is not a method)."""


def _members(path: Path, within: str = "") -> dict[str, bytes]:
    """{name: bytes} of the archive's files whose names contain ``within``."""
    with tarfile.open(path) as archive:
        out = {}
        for member in archive.getmembers():
            handle = archive.extractfile(member) if within in member.name else None
            if handle is not None:
                out[member.name] = handle.read()
        return out


@pytest.fixture(scope="module")
def runs() -> dict[str, dict]:
    """{profile: {"run": run.json, "records": [...], "episodes": {file name: bytes}}}."""
    records, run, _ = full_v7._archive()  # read once for both modules' tests
    profiles = _members(ARCHIVE)
    out = {
        "qwen3-vl-4b": {
            "run": run,
            "records": [
                r
                for r in records
                if r["seed"] == 0 and r["episode"] < EPISODES and r["method"] in ROWS.values()
            ],
            "episodes": {k.split("/")[-1]: v for k, v in _members(FULL_ARCHIVE, "/episodes/").items()},
        }
    }
    for profile in PROFILES[1:]:
        folder = f"profiles-{profile}"
        out[profile] = {
            "run": json.loads(profiles[f"{folder}/run.json"]),
            "records": [
                json.loads(line) for line in profiles[f"{folder}/episodes.jsonl"].decode().splitlines()
            ],
            "episodes": {
                k.split("/")[-1]: v for k, v in profiles.items() if k.startswith(f"{folder}/episodes/")
            },
        }
    return out


def _tables(runs) -> dict[str, dict]:
    return {p: aggregate(runs[p]["records"], n_episodes=EPISODES) for p in PROFILES}


def _readme_rows() -> dict[str, list[str]]:
    return {row[0]: row[1:] for row in readme_table(TITLE, "| method | Wild, qwen3-vl-4b |")}


def test_the_profile_runs_are_the_protocol_on_the_full_runs_episodes(runs) -> None:
    base = runs["qwen3-vl-4b"]["run"]["identity"]
    for profile in PROFILES:
        identity = runs[profile]["run"]["identity"]
        assert identity["perception"]["profile"] == profile
        assert identity["scene"] == base["scene"], profile
        assert identity["episode"] == base["episode"], profile
        # the same episode sets, byte for byte
        assert runs[profile]["episodes"] == runs["qwen3-vl-4b"]["episodes"], profile
        keys = {(r["seed"], r["scene"], r["method"], r["episode"]) for r in runs[profile]["records"]}
        assert len(keys) == len(runs[profile]["records"]), f"{profile}: a unit is recorded twice"
        expected = {
            (0, s, m, e) for s in ("wild", "suburban") for m in ROWS.values() for e in range(EPISODES)
        }
        assert keys == expected, profile
    fingerprints = {runs[p]["run"]["identity"]["perception"]["fingerprint"] for p in PROFILES}
    assert len(fingerprints) == len(PROFILES), "each profile is a perception model of its own"


def test_readme_table_is_remade_from_the_records(runs) -> None:
    tables = _tables(runs)
    rows = _readme_rows()
    assert list(rows) == list(ROWS)
    for label, method in ROWS.items():
        cells = rows[label]
        for i, scene in enumerate(("wild", "suburban")):
            for j, profile in enumerate(PROFILES):
                entry = tables[profile][(scene, method)]
                assert entry["missing"] == 0 and entry["episodes"] == EPISODES
                expected = format_cell("sr", entry["sr"])
                cell = cells[len(PROFILES) * i + j]
                assert cell == expected, (label, scene, profile, cell, expected)


def test_readme_kendall_tau_is_the_records(runs) -> None:
    tables = _tables(runs)
    section = readme_section(TITLE)
    pattern = r"Kendall's tau[^:]*?against `([\w.-]+)`: ([-\d.]+)"
    stated = {m.group(1): float(m.group(2)) for m in re.finditer(pattern, section)}
    assert set(stated) == set(PROFILES[1:])
    base = [tables["qwen3-vl-4b"][("wild", m)]["sr"][0] for m in RANKED]
    for profile, tau in stated.items():
        other = [tables[profile][("wild", m)]["sr"][0] for m in RANKED]
        assert kendalltau(base, other).statistic == pytest.approx(tau, abs=0.005), profile
