"""Packaging as a user meets it: ``python -m build`` makes an sdist and, from it, a wheel that
``twine check`` accepts; the wheel installs offline into a fresh virtual environment and runs the
README's first command (its ``nonschw-ti ...`` part) from there, not from this checkout."""
import os
import pathlib
import re
import shutil
import subprocess
import sys
import sysconfig

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _tracked_copy(dest: pathlib.Path) -> pathlib.Path:
    """The checkout's files as git has them (tracked and untracked, not ignored), copied to
    ``dest``: the build writes build/ and egg-info there, not into the checkout."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, out):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _run(cmd, **kw):
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, **kw)  # (a hang guard)
    assert out.returncode == 0, f"{cmd}: {out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out


def _readme_first_command() -> str:
    blocks = re.findall(r"```sh\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    return blocks[0].strip()


@pytest.mark.slow
def test_the_built_wheel_installs_offline_and_runs_the_readme_command(tmp_path):
    pytest.importorskip("build")
    pytest.importorskip("twine")
    src = _tracked_copy(tmp_path / "src")
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(src)])  # (sdist, then
    sdist, wheel = sorted(dist.glob("*.tar.gz")), sorted(dist.glob("*.whl"))              # the wheel from it)
    assert len(sdist) == 1 and len(wheel) == 1
    _run([sys.executable, "-m", "twine", "check", "--strict", str(sdist[0]), str(wheel[0])])

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    site = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    _run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--no-cache-dir", str(wheel[0])])
    # then the dependencies from this environment (offline), after the venv's own site-packages: the
    # package itself only from the wheel (this environment's copy, if installed, comes later on sys.path;
    # added before the install, pip would have taken it for the wheel and installed nothing)
    deps = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    pathlib.Path(site, "_test_dependencies.pth").write_text("\n".join(deps) + "\n")
    where = _run([str(py), "-c", "import nonschw_ti, nonschw_ti.scans as s; print(nonschw_ti.__file__); "
                                 "print(len(list(__import__('importlib.resources').resources.files(s).iterdir())))"],
                 cwd=tmp_path)  # (not this checkout's folder: its nonschw_ti would be imported first)
    module, specs = where.stdout.split()
    assert pathlib.Path(module).is_relative_to(venv) and int(specs) >= 29  # (the shipped specs are inside)

    command = _readme_first_command()
    assert command.startswith("pip install . && nonschw-ti ")
    args = command.split("&&", 1)[1].split()[1:]
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON", "PATH": f"{venv / 'bin'}{os.pathsep}{os.environ['PATH']}"}
    env.pop("PYTHONPATH", None)
    _run([str(venv / "bin" / "nonschw-ti"), *args], cwd=work, env=env)
    made = sorted(p.name for p in (work / "runs").iterdir())
    assert made == ["fig06a.mcap", "fig06a.pdf", "fig06a.png", "fig06a.rrd"], made
