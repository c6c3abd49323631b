"""Citations of docs/model.md resolve: every equation number and section that code, tests and docs cite
exists in docs/model.md, and nothing cites a model document outside the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL_PAGE = ROOT / "docs" / "model.md"
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml"}
OUTSIDE = "MODEL" + ".md"          # the design document, not shipped with the project


def _files() -> list[Path]:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True).stdout
        names = [ROOT / n for n in out.splitlines()]
    except (OSError, subprocess.CalledProcessError):
        names = [p for d in ("engine", "viewer", "tests", "docs", "bench", "studies") for p in (ROOT / d).rglob("*")]
        names.append(ROOT / "README.md")
    return [p for p in names if p.suffix in SUFFIXES and p.is_file()]


def _defined() -> tuple[set[str], set[str]]:
    text = MODEL_PAGE.read_text(encoding="utf-8")
    labels = set(re.findall(r"\((\d+\.\d+)\)[ \t]*$", text, flags=re.M))
    sections = set(re.findall(r"^## (\d+)\.", text, flags=re.M))
    return labels, sections


def _citations(path: Path):
    """(line number, kind, number) of every citation of docs/model.md in one file."""
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        for m in re.finditer(r"docs/model\.md`?", line):
            rest = line[m.end():]
            # equations: "(3.6)", "(5.1), (5.2)", "(5.1)-(5.3)", "(2.4) and (2.6)" right after the name
            eq = re.match(r"\s*\((\d+\.\d+)\)((?:\s*(?:,|-|and)\s*\(\d+\.\d+\))*)", rest)
            if eq:
                for num in re.findall(r"\((\d+\.\d+)\)", eq.group(0)):
                    yield no, "equation", num
            sec = re.match(r"\s+sections?\s+(\d+)((?:\s*(?:,|-|and)\s*\d+)*)", rest)
            if sec:
                for num in re.findall(r"\d+", sec.group(0)):
                    yield no, "section", num


def test_model_page_numbers_its_equations_in_order():
    """docs/model.md defines each equation number once, (s.1), (s.2), ... without gaps, in every section."""
    text = MODEL_PAGE.read_text(encoding="utf-8")
    labels = re.findall(r"\((\d+)\.(\d+)\)[ \t]*$", text, flags=re.M)
    assert labels, "docs/model.md numbers no equations"
    seen: dict[int, list[int]] = {}
    for s, n in labels:
        seen.setdefault(int(s), []).append(int(n))
    for s, nums in seen.items():
        assert nums == list(range(1, len(nums) + 1)), f"section {s}: equation numbers {nums}"


def test_every_cited_equation_and_section_exists():
    """Every 'docs/model.md (n.m)' and 'docs/model.md section n' in the repository names an equation or a
    section that docs/model.md defines, so a renumbering cannot leave a dangling citation behind."""
    labels, sections = _defined()
    missing = []
    count = 0
    for path in _files():
        for no, kind, num in _citations(path):
            count += 1
            if (kind == "equation" and num not in labels) or (kind == "section" and num not in sections):
                missing.append(f"{path.relative_to(ROOT)}:{no}: {kind} {num}")
    assert count > 50, f"only {count} citations of docs/model.md found: the pattern no longer matches"
    assert not missing, "citations of docs/model.md that it does not define:\n" + "\n".join(missing)


def test_nothing_cites_a_model_document_outside_the_repository():
    """Users cannot follow a citation of the design document that is not shipped: none is left."""
    here = Path(__file__).resolve()
    hits = [f"{p.relative_to(ROOT)}:{no}" for p in _files() if p.resolve() != here
            for no, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if OUTSIDE in line]
    assert not hits, "cites a document outside the repository: " + ", ".join(hits)
