"""The documentation's Python examples run as written."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", re.DOTALL)


def python_blocks(relative_path: str) -> list[str]:
    return PYTHON_BLOCK.findall((ROOT / relative_path).read_text())


@pytest.mark.parametrize("page", ["README.md", "docs/mrf.md"])
def test_documented_examples_run(page, tmp_path, monkeypatch):
    blocks = python_blocks(page)
    assert blocks, f"{page} has no python example"
    monkeypatch.chdir(tmp_path)  # the examples save models and logs in the working directory
    for block in blocks:
        exec(compile(block, page, "exec"), {"__name__": "__docs__"})


def github_anchor(heading: str) -> str:
    """The fragment GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_the_algorithm_pages_links_within_itself_reach_a_heading():
    text = (ROOT / "docs/mrf.md").read_text()
    anchors = {github_anchor(heading) for heading in re.findall(r"^#+ (.*)$", text, re.MULTILINE)}
    links = re.findall(r"\]\(#([^)]+)\)", text)
    assert "the-equations-as-implemented" in links
    assert set(links) <= anchors


def test_nothing_users_get_cites_the_projects_internal_spec():
    # Users have docs/mrf.md, not the project's spec file: cite its sections instead
    internal = "MRF_" + "SPEC"
    folders = ("sb3_mrf", "docs", "tests", "benchmarks", "hyperparams")
    files = [ROOT / "README.md", *(path for folder in folders for path in (ROOT / folder).rglob("*") if path.is_file())]
    citing = [str(path.relative_to(ROOT)) for path in files if path.suffix in {".py", ".md", ".yml"}
              and internal in path.read_text()]  # fmt: skip
    assert citing == []
