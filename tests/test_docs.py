"""The documentation: the site builds with no warning (its tutorials run from top to bottom),
the block library lists every block type, and every Python example of the pages and the
command lines of Getting started run as written."""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from cosim import registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "tutorials" not in p.parts and "_build" not in p.parts)


def fenced(path, language):
    """The code blocks of one language in a Markdown page, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", path.read_text(), re.S | re.M)


@pytest.fixture
def beside_the_diagrams(tmp_path, monkeypatch):
    """A fresh folder that sees the repository's diagrams/ and fmus/ as its own."""
    monkeypatch.chdir(tmp_path)
    (ROOT / "fmus" / "build").mkdir(parents=True, exist_ok=True)     # where FMUs are built
    for name in ("diagrams", "fmus"):
        os.symlink(ROOT / name, tmp_path / name)
    return tmp_path


def test_the_site_builds_without_warnings_and_runs_every_tutorial(tmp_path):
    env = dict(os.environ, COSIM_REPO=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           str(DOCS), str(tmp_path / "html")], env=env, capture_output=True,
                          text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-4000:]
    built = {p.relative_to(tmp_path / "html").as_posix() for p in (tmp_path / "html").rglob("*.html")}
    for page in ("index.html", "getting-started.html", "blocks.html", "api.html",
                 "tutorials/figure30.html", "tutorials/tuning.html"):
        assert page in built
    library = (tmp_path / "html" / "blocks.html").read_text()
    for name in registry.known_types():
        assert f'id="{name.lower()}"' in library, f"{name} is not in the block library"
    figure30 = (tmp_path / "html" / "tutorials" / "figure30.html").read_text()
    assert "stationary error" in figure30 and "<img" in figure30     # outputs of the executed cells


@pytest.mark.parametrize("page", [p for p in PAGES if fenced(p, "python")],
                         ids=lambda p: p.relative_to(DOCS).as_posix())
def test_every_python_example_of_a_page_runs(page, beside_the_diagrams):
    namespace = {"__name__": "__main__"}
    for block in fenced(page, "python"):
        exec(compile(block, str(page), "exec"), namespace)


def test_the_command_lines_of_getting_started_run(beside_the_diagrams):
    page = DOCS / "getting-started.md"
    lines = [line for block in fenced(page, "sh") for line in block.splitlines()
             if line.startswith(("cosim ", "python "))]
    assert len(lines) >= 4
    for line in lines:
        words = shlex.split(line, comments=True)
        command = [sys.executable, "-m", "cosim", *words[1:]] if words[0] == "cosim" else [sys.executable, *words[1:]]
        proc = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{line}: {proc.stderr[-2000:]}"
    assert (beside_the_diagrams / "msd.csv").stat().st_size > 0
