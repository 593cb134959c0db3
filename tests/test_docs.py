"""The README stays a newcomer's page, and the docs' links lead somewhere."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "results" / "README.md"]


def slug(title: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_and_anchors_resolve(doc):
    for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
        if target.startswith("http"):
            continue
        path, _, anchor = target.partition("#")
        file = (doc.parent / path).resolve() if path else doc
        assert file.exists(), f"{doc.name}: {target}"
        if anchor and file.suffix == ".md":
            heads = {slug(h) for h in re.findall(r"^#+ (.*)$", file.read_text(), flags=re.M)}
            assert anchor in heads, f"{doc.name}: {target}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_work_log_words(doc):
    """The docs say what is true of the code, not when or by whom it was measured."""
    words = r"this session|session before|SPEC|the issue"
    found = re.findall(words, doc.read_text())
    assert not found, f"{doc.name}: {found}"


def test_every_model_setting_named_in_docs_configs_and_code_exists():
    """A renamed or removed ``model.*`` setting leaves no stale name behind (docs, configs,
    docstrings and messages): each one named is a setting or a group of the schema."""
    from act2comm.config import as_dict, flatten, validate

    settings = set(flatten(as_dict(validate({}))))
    names = settings | {key.rsplit(".", 1)[0] for key in settings}
    files = [*DOCS, *(ROOT / "act2comm").rglob("*.yaml"), *(ROOT / "act2comm").rglob("*.py")]
    for file in files:
        for name in re.findall(r"(?<![\w/.])model\.[a-z_0-9]+(?:\.[a-z_0-9]+)*", file.read_text()):
            assert name in names or name == "model.get", f"{file.relative_to(ROOT)}: {name}"
