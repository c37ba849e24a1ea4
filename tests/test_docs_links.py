"""Every link and image of README.md and docs/ points at a file of the repository (and a
heading of it when the link has an anchor). External links (http, https, mailto) are not
fetched."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "results/README.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"```.*?```", re.S)
CODE = re.compile(r"```.*?```|`[^`\n]*`", re.S)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return s.replace(" ", "-")


def _anchors(md: Path) -> set[str]:
    text = FENCE.sub("", md.read_text())
    return {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, re.M)}


def _links(md: Path):
    text = CODE.sub("", md.read_text())
    for m in LINK.finditer(text):
        yield m.group(0).startswith("!"), m.group(1)


def test_the_documents_exist():
    assert all(p.is_file() for p in DOCS)
    assert any(img for md in DOCS for img, _ in _links(md)), "no image found at all"


@pytest.mark.parametrize("md", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_and_images_resolve(md):
    bad = []
    for is_image, target in _links(md):
        if re.match(r"^(https?|mailto):", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (md.parent / path).resolve() if path else md
        if not dest.exists():
            bad.append(f"{'image' if is_image else 'link'} {target}: {dest} missing")
        elif is_image and dest.stat().st_size < 1000:
            bad.append(f"image {target}: {dest} is not an image ({dest.stat().st_size} bytes)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"link {target}: no heading #{anchor} in {dest.name}")
    assert not bad, "\n".join(bad)


def test_slug_rule():
    assert _slug("Results of the paper study (measured)") == "results-of-the-paper-study-measured"
    assert _slug("Outputs (under `results/`)") == "outputs-under-results"
