"""The locked test environment as a newcomer meets it: the README's test command installs from
``requirements/test.lock`` with wheels only; the lock pins every requirement of the package and
of its test extra, inside pyproject's ranges, on every supported Python; and a newer release
that has only an sdist (as heyoka 7.15.0 was on Python 3.11) is passed over, not built.

The dry runs of the whole lock on each supported Python (``python -m tools.lock check``) ask
the index for every package four times (about two minutes): ``.ci/run`` runs them before it
installs anything."""
import io
import json
import pathlib
import re
import shlex
import subprocess
import sys
import tarfile

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from tools import lock

ROOT = pathlib.Path(__file__).resolve().parents[1]

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib


def _readme_test_install() -> list[str]:
    """The pip arguments of the README's second command (``pip install ARGS && python -m pytest``)."""
    blocks = re.findall(r"```sh\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    install, _, test = blocks[1].partition("&&")
    assert test.strip() == "python -m pytest"
    words = shlex.split(install)
    assert words[:2] == ["pip", "install"]
    return words[2:]


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_readme_installs_the_tests_from_the_lock_with_wheels_only():
    args = _readme_test_install()
    assert args[args.index("-c") + 1] == "requirements/test.lock"
    assert args[args.index("--only-binary") + 1] == ":all:"
    assert args[-1] == ".[test]"
    assert (ROOT / "requirements" / "test.lock").is_file()


def test_the_supported_pythons_are_those_of_the_lock():
    project = _project()
    allowed = SpecifierSet(project["requires-python"])
    assert [v for v in ("3.9", "3.10", "3.11", "3.12", "3.13", "3.14") if f"{v}.0" in allowed] == list(lock.PYTHONS)
    named = sorted(c.rsplit(":: ", 1)[1] for c in project["classifiers"] if re.fullmatch(r".*Python :: 3\.\d+", c))
    assert named == sorted(lock.PYTHONS, key=lambda v: tuple(map(int, v.split("."))))


@pytest.mark.parametrize("python", lock.PYTHONS)
def test_the_lock_pins_every_requirement_inside_its_range(python):
    project = _project()
    pins = lock.parse_lock(lock.LOCK.read_text(), python)
    env = {"python_version": python, "python_full_version": f"{python}.0", "sys_platform": "linux",
           "platform_system": "Linux", "platform_machine": "x86_64", "implementation_name": "cpython",
           "platform_python_implementation": "CPython", "os_name": "posix"}
    wanted = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    checked = 0
    for req in wanted:
        if req.marker is not None and not req.marker.evaluate({**env, "extra": "test"}):
            continue
        name = lock.canonical(req.name)
        assert name in pins, f"{req.name} ({req}) is not pinned for Python {python}: python -m tools.lock compile"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"{req.name}=={pins[name]} (Python {python}) is outside pyproject's {req.specifier}")
        checked += 1
    assert checked >= 25
    # (the lock's markers are only python_version == X, X a supported Python: nothing else to misread)
    for line in lock.LOCK.read_text().splitlines():
        marker = line.split("#", 1)[0].partition(";")[2].strip()
        if marker:
            Marker(marker)  # (parses)
            assert re.fullmatch(r'python_version == "3\.1[0-3]"', marker), line


def _fake_sdist(folder: pathlib.Path, name: str, version: str) -> pathlib.Path:
    """A release of ``name`` that exists only as an sdist (a setuptools project with no code)."""
    base = f"{name}-{version}"
    files = {
        f"{base}/pyproject.toml": '[build-system]\nrequires = ["setuptools"]\nbuild-backend = "setuptools.build_meta"\n'
                                  f'[project]\nname = "{name}"\nversion = "{version}"\n',
        f"{base}/PKG-INFO": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n",
    }
    path = folder / f"{base}.tar.gz"
    with tarfile.open(path, "w:gz") as tar:
        for member, text in files.items():
            data = text.encode()
            info = tarfile.TarInfo(member)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return path


def _pick(tmp_path, *args) -> dict:
    report = tmp_path / f"report{len(list(tmp_path.glob('report*')))}.json"
    cmd = [sys.executable, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--no-deps", "--quiet",
           "--report", str(report), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    (pick,) = json.loads(report.read_text())["install"]
    return {"version": pick["metadata"]["version"], "file": pick["download_info"]["url"].rsplit("/", 1)[-1]}


def test_a_newer_sdist_only_release_is_passed_over_by_the_locked_install(tmp_path):
    """A fake tqdm 99.0.0, sdist only, in a --find-links folder: plain pip takes it (and would
    build it); the README's locked, wheels-only install takes the locked wheel."""
    python = f"{sys.version_info[0]}.{sys.version_info[1]}"
    locked = lock.parse_lock(lock.LOCK.read_text(), python)["tqdm"]
    fake = tmp_path / "links"
    fake.mkdir()
    _fake_sdist(fake, "tqdm", "99.0.0")
    plain = _pick(tmp_path, "--no-build-isolation", "--find-links", str(fake), "tqdm")
    assert plain == {"version": "99.0.0", "file": "tqdm-99.0.0.tar.gz"}  # (pip sees the fake release)
    flags = _readme_test_install()[:-1]  # (-c requirements/test.lock --only-binary :all:)
    chosen = _pick(tmp_path, *flags, "--find-links", str(fake), "tqdm")
    assert chosen["version"] == locked and chosen["file"].endswith(".whl"), chosen
