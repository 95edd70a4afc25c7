"""The README's text for the tests that check its result tables against archived records."""

from __future__ import annotations

from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_section(title: str) -> str:
    """The README from the heading that starts with ``title`` to the next ``###`` heading."""
    text = README.read_text()
    section = text[text.index(title) :]
    return section[: section.index("\n### ", 10)]
