"""The README's text for the tests that check its result tables against archived records."""

from __future__ import annotations

from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_section(title: str) -> str:
    """The README from the heading that starts with ``title`` to the next ``###`` heading."""
    text = README.read_text()
    section = text[text.index(title) :]
    return section[: section.index("\n### ", 10)]


def readme_table(title: str, header: str) -> list[list[str]]:
    """The body rows (cells stripped) of the first table in section ``title`` whose header row starts
    with ``header``."""
    section = readme_section(title)
    rows = []
    for line in section[section.index(header) :].splitlines()[2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows
