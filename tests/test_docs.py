"""The documentation site (issue 16): ``mkdocs build --strict`` passes and runs every example.

The build runs on a copy of ``mkdocs.yml``, ``docs/`` and ``examples/`` in a temporary
folder, so the gallery is generated afresh (mkdocs-gallery skips scripts whose output is
up to date) and nothing is written into the source tree. The API reference and the
examples use the ``hopfield_id`` this test imports (the installed package or the source
tree), so the test checks what is installed.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hopfield_id
from hopfield_id.estimators.registry import ESTIMATORS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
#: Seconds the whole build may take (seven examples and the API reference; about 15 s warm
#: on the project's 2-core machine, a minute with cold Numba caches).
BUILD_TIMEOUT = 600


@pytest.fixture(scope="module")
def built_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build the site once from a copy of its sources; return the copy's folder."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocs_gallery")
    pytest.importorskip("mkdocstrings_handlers.python")
    work = tmp_path_factory.mktemp("docs")
    shutil.copytree(ROOT / "docs", work / "docs", ignore=shutil.ignore_patterns("generated"))
    shutil.copytree(ROOT / "examples", work / "examples")
    package_root = Path(hopfield_id.__file__).resolve().parents[1]
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "paths: [src]" in config
    config = config.replace("paths: [src]", f"paths: [{package_root.as_posix()!r}]")
    (work / "mkdocs.yml").write_text(config, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg", "NO_MKDOCS_2_WARNING": "1",
           "PYTHONPATH": os.pathsep.join(
               [str(package_root), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(work / "site")],
        cwd=work, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-8000:]
    return work


def test_strict_build_has_every_page(built_site: Path) -> None:
    site = built_site / "site"
    assert (site / "index.html").is_file()
    for page in ("getting-started", "tutorial", "reproduction", "conventions", "emps",
                 "sweeps", "performance", "reliability", "robots", "adaptive", "api",
                 "api/estimators", "api/robots", "generated/gallery"):
        assert (site / page / "index.html").is_file(), page
    # one page per registry entry (the high-order variants share one)
    for name in ESTIMATORS:
        page = "highorder_hopfield" if name.startswith("highorder_hopfield") else name
        assert (site / "estimators" / page / "index.html").is_file(), name
    # the build hook replaced every marker with a generated table
    hopfield = (site / "estimators" / "hopfield" / "index.html").read_text(encoding="utf-8")
    assert "<!-- settings" not in hopfield and "step_tolerance" in hopfield
    api = (site / "api" / "estimators" / "index.html").read_text(encoding="utf-8")
    assert 'id="hopfield_id.estimators.Hopfield"' in api


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_ran_and_drew_its_figure(built_site: Path, script: Path) -> None:
    gallery = built_site / "docs" / "generated" / "gallery"
    figures = sorted((gallery / "images").glob(f"mkd_glr_{script.stem}_*.png"))
    assert figures, f"{script.name} produced no figure"
    assert all(f.stat().st_size > 10_000 for f in figures)
    page = (built_site / "site" / "generated" / "gallery" / script.stem / "index.html")
    text = page.read_text(encoding="utf-8")
    assert re.search(rf"mkd_glr_{script.stem}_001\.png", text)


def test_examples_follow_the_gallery_format() -> None:
    assert len(EXAMPLES) >= 7
    for script in EXAMPLES:
        text = script.read_text(encoding="utf-8")
        assert text.startswith('"""'), script.name  # the title block
        assert "# %%" in text, script.name
        assert "plt.show(" not in text, script.name
