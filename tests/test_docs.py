"""The project's own documents: every `docs/thesis.md#anchor` the code, tests, studies or README cite exists,
and nothing points at a file outside the repository."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [*ROOT.glob("fbl_cli/**/*.py"), *(p for p in ROOT.glob("tests/*.py") if p.name != "test_docs.py"), *ROOT.glob("studies/*.yaml"),
           *ROOT.glob("benchmarks/*.py"), ROOT / "README.md"]


def anchors(markdown: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r"^#{1,6}\s+(.+?)\s*$", markdown, re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


def test_every_cited_thesis_section_exists():
    known = anchors((ROOT / "docs" / "thesis.md").read_text(encoding="utf-8"))
    cited = {(p.name, a) for p in SOURCES for a in re.findall(r"docs/thesis\.md#([\w\-]+)", p.read_text(encoding="utf-8"))}
    assert cited, "nothing cites docs/thesis.md"
    assert [c for c in cited if c[1] not in known] == []


def test_no_reference_outside_the_repository():
    bad = [(p.name, m) for p in SOURCES for m in re.findall(r"(?:/work/|\.\./shared|MECHANISM\.md)",
                                                           p.read_text(encoding="utf-8"))]
    assert bad == []
