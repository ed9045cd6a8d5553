"""Every relative link in README.md and docs/*.md resolves: the file exists, and a #anchor names
a heading of the target (GitHub's slugs)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(md: Path) -> set[str]:
    text = FENCE.sub("", md.read_text(encoding="utf-8"))
    out, seen = set(), {}
    for m in re.finditer(r"^#{1,6}\s+(.*?)\s*#*\s*$", text, re.M):
        s = slug(m.group(1))
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")
        seen[s] = n + 1
    return out


def links(md: Path):
    text = FENCE.sub("", md.read_text(encoding="utf-8"))
    text = re.sub(r"`[^`\n]*`", "", text)  # inline code is not a link
    for m in LINK.finditer(text):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto:
            continue
        yield target


CASES = [(md, t) for md in DOCS for t in links(md)]


def test_the_docs_have_links():
    assert len(CASES) > 20


@pytest.mark.parametrize("md,target", CASES,
                         ids=[f"{md.relative_to(ROOT)}->{t}" for md, t in CASES])
def test_relative_link_resolves(md, target):
    path, _, anchor = target.partition("#")
    dest = (md.parent / path).resolve() if path else md
    assert dest.exists(), f"{md.relative_to(ROOT)}: {target} does not exist"
    if anchor and dest.suffix == ".md":
        assert anchor in anchors(dest), (f"{md.relative_to(ROOT)}: #{anchor} is not a heading "
                                         f"of {dest.relative_to(ROOT)}")


def test_slug_rule():
    assert slug("5. Battery (2.5), per second, in order") == "5-battery-25-per-second-in-order"
    assert slug("`xlsim erv --gears SPEC`: what a gearbox changes") == \
        "xlsim-erv---gears-spec-what-a-gearbox-changes"
