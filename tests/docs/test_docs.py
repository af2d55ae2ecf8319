"""The documentation site builds strictly, and its getting-started code runs."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
MAX_LINES = 400


def python_blocks(page: Path) -> list[str]:
    """The fenced ``python`` code blocks of a Markdown page, in order."""
    return re.findall(r"^```python\n(.*?)^```", page.read_text(), flags=re.S | re.M)


def test_the_site_builds_strictly_with_every_link_and_reference_resolved(tmp_path):
    # strict: a broken link or anchor, a missing page or a docstring mkdocstrings cannot
    # parse fails the build (mkdocs.yml turns every validation into a warning).
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert out.returncode == 0, out.stderr[-4000:]
    for page in ("getting-started", "results", "history", "api/agents", "world/envs"):
        assert (tmp_path / page / "index.html").is_file(), page
    api = (tmp_path / "api" / "envs" / "index.html").read_text()
    assert "sadem.envs.manipulate.ManipulateEnv" in api


def test_the_getting_started_code_blocks_run_in_order(tmp_path):
    blocks = python_blocks(DOCS / "getting-started.md")
    assert len(blocks) >= 2
    script = tmp_path / "getting_started.py"
    script.write_text("\n\n".join(blocks))
    out = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-4000:]
    assert "scripted:" in out.stdout and "low_single:" in out.stdout


def test_no_markdown_file_is_longer_than_a_page():
    pages = [ROOT / "README.md", *DOCS.rglob("*.md"), *(ROOT / "benchmarks").rglob("*.md")]
    long = {
        str(p.relative_to(ROOT)): n
        for p in pages
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not long, f"Markdown files over {MAX_LINES} lines (split them): {long}"


def test_every_page_under_docs_is_in_the_navigation():
    nav = (ROOT / "mkdocs.yml").read_text()
    missing = [
        str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if f" {p.relative_to(DOCS)}" not in nav
    ]
    assert not missing, f"pages missing from mkdocs.yml's nav: {missing}"
