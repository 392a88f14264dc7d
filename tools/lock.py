"""The locked test environment: ``requirements/test.lock``, made and checked.

    python -m tools.lock compile     # regenerate the lock (needs uv: pip install uv)
    python -m tools.lock check       # each supported Python resolves the lock to wheels only
    python -m tools.lock pythons     # the supported Pythons on this machine ("VERSION PATH" lines)

The package's own dependencies are ranges (``pyproject.toml``); the lock pins the whole test
environment to exact versions, one resolution per supported Python, each from wheels only
(``uv pip compile --no-build``: a release that has only an sdist for that Python is passed over,
never built). The resolutions are merged into one pip constraints file: a pin that is the same
on every Python is one line, the others carry a ``python_version`` marker. The README's test
command and ``.ci/run`` install with ``-c requirements/test.lock --only-binary :all:``.

``check`` asks each supported Python's own pip (found on PATH or in pyenv's versions folder)
for a dry run of that install and reads its report: every pick must be a wheel, at the locked
version. A failure is one line naming the package and the Python; a Python that is not on this
machine is named as not checked. The lock is made for manylinux x86_64 (CI's platform).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements" / "test.lock"
#: The Pythons the package supports (pyproject's requires-python and classifiers).
PYTHONS = ("3.10", "3.11", "3.12", "3.13")
#: The install's flags beside ``-c LOCK`` (the README's test command uses the same).
FLAGS = ("--only-binary", ":all:")
PLATFORM = "x86_64-manylinux_2_28"
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)")


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def parse_lock(text: str, python: str) -> dict[str, str]:
    """The pins of a lock (or of one uv resolution) that apply on ``python`` ("3.11")."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        match = _PIN.match(line)
        if not match:
            continue
        marker = line.partition(";")[2].strip()
        if marker:
            wanted = re.fullmatch(r"python_version\s*==\s*['\"]([0-9.]+)['\"]", marker)
            if not wanted:
                raise ValueError(f"{LOCK.name}: a marker other than python_version == X: {line}")
            if wanted.group(1) != python:
                continue
        pins[canonical(match.group(1))] = match.group(2)
    return pins


def merge(resolutions: dict[str, dict[str, str]]) -> str:
    """One constraints file from the per-Python pins: common pins bare, the rest marked."""
    names = sorted({name for pins in resolutions.values() for name in pins})
    lines = []
    for name in names:
        versions = {py: pins[name] for py, pins in resolutions.items() if name in pins}
        if len(set(versions.values())) == 1:  # (a pin where the package is not needed constrains nothing)
            lines.append(f"{name}=={next(iter(versions.values()))}")
        else:
            lines.extend(f'{name}=={v} ; python_version == "{py}"' for py, v in versions.items())
    return "\n".join(lines) + "\n"


def compile_lock(uv: str) -> str:
    resolutions = {}
    with tempfile.TemporaryDirectory() as tmp:
        for python in PYTHONS:
            out = pathlib.Path(tmp, f"{python}.txt")
            cmd = [uv, "pip", "compile", str(ROOT / "pyproject.toml"), "--extra", "test", "--python-version",
                   python, "--python-platform", PLATFORM, "--no-build", "--no-header", "--no-annotate",
                   "--quiet", "-o", str(out)]
            env = {**os.environ, "UV_PYTHON_DOWNLOADS": "never"}
            done = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if done.returncode != 0:
                raise SystemExit(f"lock: uv could not resolve the test extra for Python {python}: "
                                 + (done.stderr.strip().splitlines() or ["(no message)"])[-1])
            resolutions[python] = parse_lock(out.read_text(), python)
    header = ("# The locked test environment: exact versions, wheels only, one resolution per Python\n"
              f"# ({', '.join(PYTHONS)}; {PLATFORM}). Made by `python -m tools.lock compile` (uv pip compile\n"
              "# --no-build), checked by `python -m tools.lock check`. Used as pip constraints:\n"
              '#   pip install -c requirements/test.lock --only-binary :all: ".[test]"\n')
    return header + merge(resolutions)


def find_python(version: str) -> str | None:
    """An interpreter of ``version`` on this machine: on PATH, else in pyenv's versions folder."""
    for name in (f"python{version}",):
        found = shutil.which(name)
        if found and _version_of(found) == version:
            return found
    root = pathlib.Path(os.environ.get("PYENV_ROOT", pathlib.Path.home() / ".pyenv")) / "versions"
    for candidate in sorted(root.glob(f"{version}.*"), reverse=True):
        exe = candidate / "bin" / f"python{version}"
        if exe.exists() and _version_of(str(exe)) == version:
            return str(exe)
    if f"{sys.version_info[0]}.{sys.version_info[1]}" == version:
        return sys.executable
    return None


def _version_of(exe: str) -> str | None:
    try:
        out = subprocess.run([exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def dry_run(python: str, *, lock: pathlib.Path = LOCK, target: str = ".[test]", extra=()) -> list[dict]:
    """What pip on ``python`` would install for ``target`` under the lock: the report's picks."""
    with tempfile.TemporaryDirectory() as tmp:
        report = pathlib.Path(tmp, "report.json")
        cmd = [python, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--quiet", "--report",
               str(report), "-c", str(lock), *FLAGS, *extra, target]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=1800)
        if done.returncode != 0:
            errors = [line for line in done.stderr.splitlines() if line.startswith("ERROR")]
            raise LookupError(errors[0] if errors else done.stderr.strip()[-300:])
        return json.loads(report.read_text())["install"]


def check_python(version: str, exe: str) -> list[str]:
    """The problems of the lock on one Python, each one line."""
    pins = parse_lock(LOCK.read_text(), version)
    try:
        picks = dry_run(exe)
    except LookupError as exc:
        return [f"Python {version}: the locked install does not resolve: {exc}"]
    problems = []
    for pick in picks:
        name = canonical(pick["metadata"]["name"])
        if name == "nonschw-ti":
            continue
        url = pick["download_info"]["url"]
        version_ = pick["metadata"]["version"]
        if not url.endswith(".whl"):
            problems.append(f"Python {version}: {name} {version_} would be built from {url.rsplit('/', 1)[-1]}")
        if name not in pins:
            problems.append(f"Python {version}: {name} {version_} is not in {LOCK.name} (regenerate the lock)")
        elif pins[name] != version_:
            problems.append(f"Python {version}: {name} {version_} picked, {pins[name]} locked")
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.lock", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("compile", help="regenerate requirements/test.lock (needs uv)")
    check = sub.add_parser("check", help="each supported Python resolves the lock to wheels only")
    check.add_argument("--require", action="store_true", help="fail when a supported Python is not on this machine")
    sub.add_parser("pythons", help="print 'VERSION PATH' for each supported Python on this machine")
    args = parser.parse_args(argv)
    if args.what == "pythons":
        for version in PYTHONS:
            exe = find_python(version)
            if exe:
                print(version, exe)
        return 0
    if args.what == "compile":
        uv = shutil.which("uv")
        if uv is None:
            print("lock: uv is not on PATH (pip install uv)", file=sys.stderr)
            return 2
        LOCK.parent.mkdir(exist_ok=True)
        LOCK.write_text(compile_lock(uv))
        print(f"wrote {LOCK.relative_to(ROOT)}")
        return 0
    failed = False
    for version in PYTHONS:
        exe = find_python(version)
        if exe is None:
            print(f"lock: Python {version} not checked: no interpreter on this machine",
                  file=sys.stderr if args.require else sys.stdout)
            failed |= args.require
            continue
        problems = check_python(version, exe)
        for line in problems:
            print(f"lock: {line}", file=sys.stderr)
        if not problems:
            print(f"lock: Python {version} ({exe}): every pick a wheel at its locked version")
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
