"""The documentation site builds without a warning: every page in the nav, every link and anchor
resolving, every API identifier importable (mkdocs-material + mkdocstrings, strict mode)."""
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_docs_site_builds_strictly(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "site" / "reference" / "index.html").exists()


def test_readme_is_a_front_page_with_the_two_commands_first():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    blocks = [b.split("```", 1)[0].strip() for b in text.split("```sh\n")[1:]]
    assert blocks[:2] == ['pip install . && nonschw-ti scan fig06a --preset quick',
                          'pip install ".[test]" && python -m pytest']


def test_the_spec_files_example_is_the_shipped_file():
    """docs/specs.md shows scans/fig06a.toml "complete": it must be that file."""
    text = (ROOT / "docs" / "specs.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```\n", 1)[0]
    assert block == (ROOT / "scans" / "fig06a.toml").read_text().rstrip("\n") + "\n"
