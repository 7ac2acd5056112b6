"""The documentation site builds in strict mode, and strict mode catches a broken cross-reference.

Docstrings and pages link to the API with mkdocstrings' autorefs syntax (`[text][spherekit.name]`);
a target that is not rendered on some page must fail the build, not render as plain text.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytest.importorskip("mkdocs", reason="building the docs needs mkdocs")
pytest.importorskip("mkdocstrings", reason="building the docs needs mkdocstrings (mkdocstrings-python)")
yaml = pytest.importorskip("yaml", reason="mkdocs.yml is read with PyYAML (a mkdocs dependency)")


def mkdocs_build(config: Path, site: Path, *extra: str) -> subprocess.CompletedProcess:
    """Run `mkdocs build` with `config` into `site`, importing spherekit from this checkout.

    Never with `-q`: mkdocs then drops its warnings before strict mode counts them, and a strict
    build with warnings succeeds.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "-f", str(config), "-d", str(site), *extra],
                          check=False, cwd=config.parent, capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    r = mkdocs_build(REPO / "mkdocs.yml", tmp_path / "site", "--strict")
    assert r.returncode == 0, r.stdout + r.stderr
    api = (tmp_path / "site" / "api" / "core" / "index.html").read_text(encoding="utf-8")
    # a docstring cross-reference became a link to the object's anchor on the page
    assert 'href="#spherekit.projections.base.Projection.pixel_to_ray"' in api


def small_site(tmp_path: Path, page: str, module_source: str | None = None) -> Path:
    """A one-page site with the project's own mkdocs.yml settings (plugins, `strict`), and optionally
    a throwaway module `broken_refs` to render on that page."""
    config = yaml.safe_load((REPO / "mkdocs.yml").read_text(encoding="utf-8"))
    for key in ("nav", "exclude_docs", "repo_url"):
        config.pop(key, None)
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text(page, encoding="utf-8")
    if module_source is not None:
        (tmp_path / "broken_refs.py").write_text(module_source, encoding="utf-8")
        for plugin in config["plugins"]:
            if isinstance(plugin, dict) and "mkdocstrings" in plugin:
                plugin["mkdocstrings"]["handlers"]["python"]["paths"] = [str(tmp_path)]
    path = tmp_path / "mkdocs.yml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    return path


def test_project_config_is_strict():
    assert yaml.safe_load((REPO / "mkdocs.yml").read_text(encoding="utf-8"))["strict"] is True


def test_a_resolving_reference_builds(tmp_path):
    config = small_site(tmp_path, "# Page\n\nSee [`broken_refs.f`][broken_refs.f].\n\n::: broken_refs\n",
                        '"""Links to [`f`][broken_refs.f]."""\n\n\ndef f():\n    """A function."""\n')
    r = mkdocs_build(config, tmp_path / "site")
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_broken_reference_in_a_docstring_fails_the_build(tmp_path):
    config = small_site(tmp_path, "# Page\n\n::: broken_refs\n",
                        '"""Links to [`g`][broken_refs.no_such_function]."""\n\n\ndef f():\n    """A function."""\n')
    r = mkdocs_build(config, tmp_path / "site")  # no --strict: the project's config must be strict itself
    assert r.returncode != 0
    assert "broken_refs.no_such_function" in r.stdout + r.stderr


def test_a_broken_reference_in_a_page_fails_the_build(tmp_path):
    config = small_site(tmp_path, "# Page\n\nSee [`rotate`][spherekit.no_such_name].\n")
    r = mkdocs_build(config, tmp_path / "site")
    assert r.returncode != 0
    assert "spherekit.no_such_name" in r.stdout + r.stderr
