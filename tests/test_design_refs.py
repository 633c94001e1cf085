"""Every citation of the design contract points at docs/design.md, and at a section it has.

The code and docs cite the contract as "docs/design.md section N" (or "sections N to M",
"section N step K"); no text may point at a design document outside the repository.
"""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"
SCANNED = ["vlrc_eval", "docs", "tests", "benchmarks", "protocols", "ci"]
SUFFIXES = {".py", ".md", ".toml", ".txt", ".json", ".cfg", ".sh", ".yml", ".yaml"}

# Built from pieces so that this file does not match itself.
FOREIGN = re.compile("|".join([r"\bDESIGN" + r"('s)?\s+sections?\b",
                               r"\bDESIGN" + r"(:|'s\b| keys\b)",
                               r"shared/" + r"DESIGN"]))
CITATION = re.compile(r"design\.md\s+sections?\s+(\d+)((?:\s*(?:/|,|and|to|-)\s*\d+)*)"
                      r"(?:\s+steps?\s+(\d+)((?:\s*(?:,|and|to|-)\s*\d+)*))?")


def scanned_files():
    files = [ROOT / "README.md"]
    for folder in SCANNED:
        base = ROOT / folder
        if base.is_dir():
            files += [p for p in base.rglob("*") if p.is_file() and p.suffix in SUFFIXES
                      and "__pycache__" not in p.parts]
    return sorted(files)


def design_sections() -> dict[int, set[int]]:
    """Section number -> the numbers of its numbered steps ("1. **Window**" lines)."""
    sections: dict[int, set[int]] = {}
    current = None
    for line in DESIGN.read_text().splitlines():
        heading = re.match(r"## (\d+)\. \S", line)
        if heading:
            current = int(heading.group(1))
            sections[current] = set()
        elif current is not None:
            step = re.match(r"(\d+)\. \S", line)
            if step:
                sections[current].add(int(step.group(1)))
    return sections


def numbers(first: str, rest: str) -> list[int]:
    """'3', ' to 5' -> [3, 4, 5]; '6', '/7' -> [6, 7]; '1', ', 4, 5' -> [1, 4, 5]."""
    values = [int(first)]
    for sep, value in re.findall(r"\s*(/|,|and|to|-)\s*(\d+)", rest or ""):
        value = int(value)
        if sep in ("to", "-"):
            values += list(range(values[-1] + 1, value + 1))
        else:
            values.append(value)
    return values


def citations(text: str):
    flat = " ".join(text.split())  # citations may wrap across lines
    for match in CITATION.finditer(flat):
        sections = numbers(match.group(1), match.group(2))
        steps = numbers(match.group(3), match.group(4)) if match.group(3) else []
        yield match.group(0), sections, steps


def test_design_doc_has_numbered_sections():
    sections = design_sections()
    assert sorted(sections) == list(range(1, len(sections) + 1)), sections
    assert len(sections) >= 8
    assert sections[5] == {1, 2, 3, 4, 5, 6}, "section 5 lists the protocol's six steps"


@pytest.mark.parametrize("path", scanned_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_reference_outside_the_repository(path):
    text = path.read_text(errors="replace")
    bad = [f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)!r}"
           for m in FOREIGN.finditer(text)]
    assert not bad, "cite docs/design.md section N instead:\n" + "\n".join(bad)


def test_every_cited_section_exists():
    sections = design_sections()
    bad, seen = [], 0
    for path in scanned_files():
        for cited, numbers_, steps in citations(path.read_text(errors="replace")):
            seen += 1
            missing = [n for n in numbers_ if n not in sections]
            if missing:
                bad.append(f"{path.relative_to(ROOT)}: {cited!r}: no section {missing}")
            elif steps and len(numbers_) == 1:
                lost = [s for s in steps if s not in sections[numbers_[0]]]
                if lost:
                    bad.append(f"{path.relative_to(ROOT)}: {cited!r}: section {numbers_[0]} "
                               f"has no step {lost}")
    assert not bad, "\n".join(bad)
    assert seen > 50  # the scan reads the files that cite the contract


def test_the_checks_catch_what_they_look_for():
    """The patterns find a foreign reference, a missing section and a missing step."""
    assert FOREIGN.search("see " + "DESIGN" + " section 2")
    assert FOREIGN.search("../shared/" + "DESIGN.md")
    assert not FOREIGN.search("docs/design.md section 2")
    found = list(citations("docs/design.md sections 3 to 5, and docs/design.md\n  section 5 "
                           "steps 1, 4, 5; docs/design.md section 6/7"))
    assert [(s, t) for _, s, t in found] == [([3, 4, 5], []), ([5], [1, 4, 5]), ([6, 7], [])]
