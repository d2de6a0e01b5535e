"""Every relative link in the README and docs/ names a file of the checkout (a moved or renamed
document leaves no dead link behind), and every document in docs/ is reachable from the README."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _docs():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _relative_targets(md: Path):
    for target in LINK.findall(md.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue                      # a URL (http:, file:) or an anchor in the same page
        yield target, (md.parent / target.split("#")[0]).resolve()


def test_every_relative_link_names_an_existing_file():
    dead = [(md.relative_to(ROOT).as_posix(), t) for md in _docs() for t, path in _relative_targets(md) if not path.exists()]
    assert not dead, dead


def test_every_document_is_linked_from_the_readme():
    linked = {path for _, path in _relative_targets(ROOT / "README.md")}
    orphans = [p.name for p in sorted((ROOT / "docs").glob("*.md")) if p.resolve() not in linked]
    assert not orphans, orphans
