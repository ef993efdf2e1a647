"""Every relative link in the README, docs/, experiments/ and tools/ leads somewhere: the file exists and, for a
`page.md#anchor` link, the page has a heading with that anchor (GitHub's rule: lower case, spaces
to hyphens, punctuation dropped, a repeated heading gets -1, -2, ...). Sections move between pages
as the docs grow; a link left pointing at the old page fails here rather than on a reader."""

import re
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#+\s+(.*)")


def pages() -> list[Path]:
    """The README, docs/ and the READMEs of experiments/ and tools/ (they link into docs/ and back)."""
    return [
        ROOT / "README.md",
        *sorted((ROOT / "docs").rglob("*.md")),
        *sorted((ROOT / "experiments").rglob("*.md")),
        *sorted((ROOT / "tools").glob("*.md")),
    ]


def slug(heading: str) -> str:
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


@cache  # many links point into the same few pages: read each once
def anchors(page: Path) -> frozenset[str]:
    found, seen, in_code = set(), {}, False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else HEADING.match(line)
        if match:
            base = slug(match.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            found.add(base if n == 0 else f"{base}-{n}")
    return frozenset(found)


def broken_links(page: Path, root: Path = ROOT) -> list[str]:
    broken = []
    for number, line in enumerate(page.read_text().splitlines(), 1):
        for target in LINK.findall(line):
            if re.match(r"[a-z]+:", target):  # http(s), mailto: not ours to check offline
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            where = f"{page.relative_to(root)}:{number}: {target}"
            if not dest.exists():
                broken.append(f"{where} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                broken.append(f"{where} (no heading with anchor #{anchor} in {dest.name})")
    return broken


def test_slug_follows_githubs_rule():
    assert (
        slug("16 minutes on an H100 at (0.45, 0.8, 0.8) rad: it climbs")
        == "16-minutes-on-an-h100-at-045-08-08-rad-it-climbs"
    )
    assert slug("What an action means") == "what-an-action-means"


def test_every_relative_link_in_the_docs_resolves():
    assert len(pages()) > 5, "expected README.md and the pages under docs/"
    broken = [entry for page in pages() for entry in broken_links(page)]
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_a_link_to_a_missing_anchor_is_reported(tmp_path):
    (tmp_path / "a.md").write_text("# Title\n\n## Kept section\n")
    page = tmp_path / "b.md"
    page.write_text("[ok](a.md#kept-section) [moved](a.md#moved-section) [gone](c.md)\n")
    broken = broken_links(page, root=tmp_path)
    assert len(broken) == 2
    assert "#moved-section" in broken[0] and "c.md" in broken[1]
