"""The documentation site builds without a warning: every page in the nav, every link and anchor
resolving, every API identifier importable, every notebook of the gallery executed without an
error (mkdocs-material + mkdocstrings + mkdocs-jupyter, strict mode). The site is built once per
session (``docs_site``); tests/products/test_notebooks.py checks the notebooks' outputs on it."""
import pathlib

import pytest

from docs_site import built_site

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    return built_site(tmp_path_factory)


def test_docs_site_builds_strictly(site):
    assert site.returncode == 0, site.stderr[-3000:]
    assert (site.path / "reference" / "index.html").exists()
    assert (site.path / "gallery" / "index.html").exists()


def test_readme_is_a_front_page_with_the_two_commands_first():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    blocks = [b.split("```", 1)[0].strip() for b in text.split("```sh\n")[1:]]
    assert blocks[:2] == ['pip install . && nonschw-ti scan fig06a --preset quick',
                          'pip install -c requirements/test.lock --only-binary :all: ".[test]" && python -m pytest']


def test_the_spec_files_example_is_the_shipped_file():
    """docs/specs.md shows scans/fig06a.toml "complete": it must be that file."""
    text = (ROOT / "docs" / "specs.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```\n", 1)[0]
    assert block == (ROOT / "scans" / "fig06a.toml").read_text().rstrip("\n") + "\n"
