"""The front page and results/ (issue 33): the README fits a screen, and every entry at the top of
``results/`` is named in the docs, so that a reader finds the page that gives its command."""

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


def test_the_readme_fits_a_screen_and_names_only_files_that_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 170
    for m in re.finditer(r"`((?:docs|experiments|results|rhex_gym|wrappers)/[^`\s]*[A-Za-z0-9])`",
                         readme):
        assert (ROOT / m.group(1)).exists(), f"README names {m.group(1)}, which does not exist"
