"""The documentation stands alone and its links and commands hold.

A user gets this repository and nothing else, so nothing in it may send them to a file outside it (the project's
working notes were once cited as ``REFERENCE.md`` / ``DESIGN.md`` in ``../shared``). Every relative link of the
README and of ``docs/*.md`` must reach a file (and heading) that exists, and every ``python -m samenav...`` they
name must be a command ``python -m samenav`` lists.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from samenav.__main__ import commands

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("src", "conf", "docs", "benchmarks", "tests", "README.md", "Makefile", "pyproject.toml")
TEXT_SUFFIXES = {".py", ".yaml", ".yml", ".md", ".txt", ".toml", ".cfg", ".json", ".sh", ""}
SKIPPED_DIRS = {"__pycache__", "results"}  # results: machine-written benchmark output, not prose
OUTSIDE = re.compile(r"REFERENCE\.md|REFERENCE\s*§|DESIGN\.md|\.\./shared|/shared/(?:REFERENCE|DESIGN|paper)")
LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _text_files() -> list[Path]:
    files = []
    for name in SCANNED:
        path = ROOT / name
        candidates = [path] if path.is_file() else sorted(path.rglob("*"))
        for f in candidates:
            if not f.is_file() or f.suffix not in TEXT_SUFFIXES or f.name.startswith("."):
                continue
            rel = f.relative_to(ROOT).parts
            if any(part in SKIPPED_DIRS or part.endswith(".egg-info") for part in rel) or f == Path(__file__).resolve():
                continue  # this file names what it looks for
            files.append(f)
    return files


def _prose(text: str) -> str:
    """Markdown without fenced code blocks and inline code, where brackets are not links."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def _anchors(md: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file: lower case, punctuation dropped, spaces as hyphens."""
    out = set()
    for line in _prose(md.read_text(encoding="utf-8")).splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"\s", "-", re.sub(r"[^\w\- ]", "", title)))
    return out


def test_nothing_refers_to_files_outside_the_repository() -> None:
    files = _text_files()
    assert len(files) > 50  # the scan sees the tree
    hits = [
        f"{f.relative_to(ROOT)}:{i}: {line.strip()[:100]}"
        for f in files
        for i, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
        if OUTSIDE.search(line)
    ]
    assert not hits, "references to files outside the repository:\n" + "\n".join(hits)


def test_the_scan_would_catch_an_outside_reference() -> None:
    for line in ("see REFERENCE.md §2", "(REFERENCE §4)", "../shared/fixtures", "DESIGN.md"):
        assert OUTSIDE.search(line), line
    for line in ("the reference path", "REFERENCE_STEP = 0.25", "shared memory"):
        assert not OUTSIDE.search(line), line


def broken_links(md: Path) -> list[str]:
    """The relative links of ``md`` whose file (or heading) does not exist."""
    broken = []
    for target in LINK.findall(_prose(md.read_text(encoding="utf-8"))):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto: ...
            continue
        path, _, anchor = target.partition("#")
        dest = (md.parent / path).resolve() if path else md
        rel = os.path.relpath(dest, ROOT)
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target} (no heading #{anchor} in {rel})")
    return broken


@pytest.mark.parametrize("md", DOCS, ids=[str(d.relative_to(ROOT)) for d in DOCS])
def test_every_relative_link_points_at_a_file_that_exists(md: Path) -> None:
    broken = broken_links(md)
    assert not broken, f"{md.relative_to(ROOT)}: broken links: {', '.join(broken)}"


def test_broken_links_are_found(tmp_path: Path) -> None:
    (tmp_path / "b.md").write_text("# Some Heading: here\n", encoding="utf-8")
    md = tmp_path / "a.md"
    md.write_text("[ok](b.md) [ok](b.md#some-heading-here) [web](https://example.org/x) `[code](nope.md)`\n"
                  "[gone](missing.md) [bad anchor](b.md#other) ![img](pic.png)\n", encoding="utf-8")  # fmt: skip
    rel = os.path.relpath(tmp_path / "b.md", ROOT)
    assert broken_links(md) == ["missing.md (no such file)", f"b.md#other (no heading #other in {rel})"]


def test_the_readme_links_the_docs_it_promises() -> None:
    links = set(LINK.findall(_prose((ROOT / "README.md").read_text(encoding="utf-8"))))
    for page in ("docs/results.md", "docs/real-data.md", "docs/checkpoints.md", "docs/formats.md", "LICENSE"):
        assert page in links, page


@pytest.mark.parametrize("md", DOCS, ids=[str(d.relative_to(ROOT)) for d in DOCS])
def test_every_documented_command_exists(md: Path) -> None:
    known = {c.module for c in commands()}
    named = set(re.findall(r"python -m (samenav[\w.]*)", md.read_text(encoding="utf-8")))
    named.discard("samenav")  # the listing itself
    assert named <= known, f"{md.relative_to(ROOT)} names commands that do not exist: {sorted(named - known)}"


def _exists(path: str) -> bool:
    """A repository path, or a pytest node id ``tests/x.py::test_name`` whose test function is there."""
    file, _, test = path.partition("::")
    if not test:
        return (ROOT / file).exists()
    name = test.split("::")[-1].split("[")[0]
    return (ROOT / file).is_file() and f"def {name}(" in (ROOT / file).read_text(encoding="utf-8")


@pytest.mark.parametrize("md", DOCS, ids=[str(d.relative_to(ROOT)) for d in DOCS])
def test_every_repository_path_the_docs_name_exists(md: Path) -> None:
    """Paths in code spans (`conf/...`, `experiments/acceptance/...`) that a reader would open; patterns skipped."""
    named = re.findall(r"`((?:conf|docs|experiments|benchmarks|src|tests)/[^`\s]*)`", md.read_text(encoding="utf-8"))
    missing = [p for p in named if not re.search(r"[{}<>*|]|\.\.\.", p) and not _exists(p)]
    assert not missing, f"{md.relative_to(ROOT)} names paths that do not exist: {missing}"


def test_a_named_test_must_exist_in_its_file() -> None:
    assert _exists("tests/test_docs.py::test_a_named_test_must_exist_in_its_file")
    assert not _exists("tests/test_docs.py::test_that_was_renamed")
    assert not _exists("conf/no_such_group.yaml")
