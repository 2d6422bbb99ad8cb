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


#: Pages opened in headless Chromium: the home page, the pages with the most maths and the
#: API pages with the most docstrings (each takes a few seconds).
RENDERED_PAGES = ("index", "getting-started", "tutorial", "robots", "high-order",
                  "api/estimators", "api/studies", "api/model")
#: Raw text a page shows when the maths or the docstring markup was not rendered.
RAW_TEX = ("\\(", "\\)", "\\[", "$$", ":math:")
RAW_ROLES = re.compile(r":(class|func|meth|mod|attr|data|obj|exc|math):(`|<code>)")
MATH_ELEMENT = re.compile(r'<(span|div) class="arithmatex">(?P<inner>.{0,40})', re.S)


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs the Debian package)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return found


def _rendered_dom(chromium: str, page: Path) -> str:
    """The page's DOM after its scripts ran, with no network (file:// and a dead proxy)."""
    proc = subprocess.run(
        [chromium, "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
         "--proxy-server=127.0.0.1:9", "--virtual-time-budget=15000",
         "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def _text_outside_code(html: str) -> str:
    return re.sub(r"<(pre|code|script|style)\b.*?</\1>", "", html, flags=re.S)


def test_site_ships_its_maths_renderer(built_site: Path) -> None:
    config = (built_site / "mkdocs.yml").read_text(encoding="utf-8")
    assert "http://" not in config.split("extra_javascript:")[1].split("hooks:")[0]
    assert "https://" not in config.split("extra_javascript:")[1].split("hooks:")[0]
    vendor = built_site / "site" / "javascripts" / "vendor" / "mathjax"
    assert (vendor / "tex-svg-full.js").stat().st_size > 1_000_000
    assert "Apache License" in (vendor / "LICENSE").read_text(encoding="utf-8")


@pytest.mark.parametrize("name", RENDERED_PAGES)
def test_page_renders_offline(built_site: Path, name: str) -> None:
    """No raw TeX or docstring role text is left once the page's scripts ran offline."""
    page = built_site / "site" / name / "index.html"
    if name == "index":
        page = built_site / "site" / "index.html"
    source = page.read_text(encoding="utf-8")
    dom = _rendered_dom(_chromium(), page)
    assert "</html>" in dom
    text = _text_outside_code(dom)
    for raw in RAW_TEX:
        assert raw not in text, (name, raw, text[max(0, text.find(raw) - 200):][:400])
    roles = RAW_ROLES.findall(dom)
    assert not roles, (name, roles[:10])
    # every piece of maths became MathJax output
    expected = len(MATH_ELEMENT.findall(source))
    rendered = [m["inner"] for m in MATH_ELEMENT.finditer(dom)]
    assert all(inner.lstrip().startswith("<mjx-container") for inner in rendered), (
        name, [r for r in rendered if not r.lstrip().startswith("<mjx-container")][:5])
    assert len(rendered) >= expected
    if name in ("getting-started", "tutorial", "api/model"):
        assert expected > 0 and dom.count("<mjx-container") >= expected


def test_api_pages_have_no_raw_roles(built_site: Path) -> None:
    """Docstring roles and directives became cross-references, maths and code on every API page."""
    found = {}
    for page in sorted((built_site / "site" / "api").rglob("index.html")):
        html = page.read_text(encoding="utf-8")
        hits = RAW_ROLES.findall(html) + re.findall(r"\.\. (?:math|code-block)::", html)
        if hits:
            found[page.parent.name] = len(hits)
    assert not found, found


def test_recommended_estimator_example_runs() -> None:
    """The docstring example of ``recommended_estimator`` (a real model file) runs as shown."""
    import doctest

    from hopfield_id.estimators import recommended

    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(recommended.recommended_estimator,
                                    globs=vars(recommended)) if t.examples]
    assert tests and "model_from_toml_text" in tests[0].examples[1].source
    for test in tests:
        runner.run(test)
    assert runner.summarize(verbose=False).failed == 0


def test_examples_follow_the_gallery_format() -> None:
    assert len(EXAMPLES) >= 7
    for script in EXAMPLES:
        text = script.read_text(encoding="utf-8")
        assert text.startswith('"""'), script.name  # the title block
        assert "# %%" in text, script.name
        assert "plt.show(" not in text, script.name
