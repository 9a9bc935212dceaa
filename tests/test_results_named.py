"""Every entry at the top of ``results/`` is named in the docs (issue 33): a reader finds, for
each file or folder there, the page that gives the command that makes it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def named_entries(text: str) -> set[str]:
    """The top-level entries of ``results/`` that ``text`` names as ``results/<entry>``."""
    return {m.group(1) for m in re.finditer(r"results/([A-Za-z0-9_.\-]+)", text)}


def unnamed(results: Path, docs: list[Path]) -> list[str]:
    """Entries of ``results`` (files and folders) that none of ``docs`` names."""
    named: set[str] = set()
    for d in docs:
        named |= named_entries(d.read_text(encoding="utf-8"))
    return sorted(p.name for p in results.iterdir() if p.name not in named)


def test_the_checker_sees_a_missing_name(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "a.json").write_text("{}")
    (tmp_path / "results" / "models").mkdir()
    doc = tmp_path / "doc.md"
    doc.write_text("`python x.py --json results/a.json`, results/a.jsonl")
    assert unnamed(tmp_path / "results", [doc]) == ["models"]


def test_every_results_entry_is_named_in_the_docs_or_readme():
    docs = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    missing = unnamed(ROOT / "results", docs)
    assert not missing, f"results/ entries named in no doc: {missing}"
