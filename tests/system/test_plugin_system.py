"""A system added by an installed package (the entry-point group ``nonschw_ti.systems``): the
command line, a spec and a journal know it as they know the shipped ones. The package is made
here: a folder on PYTHONPATH holding a module and its dist-info with the entry point (as pip
installs one), whose system is this suite's toy oscillators (``test_toy_system.TOY``)."""
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.scan import read_dataset
from nonschw_ti.system import contract

HERE = pathlib.Path(__file__).resolve().parent

PLUGIN = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
from test_toy_system import TOY as SYSTEM
"""

BROKEN = """
raise ImportError("a dependency of the broken plugin is missing")
"""


def _installed(root: pathlib.Path, name: str, module: str, text: str, target: str) -> None:
    """``root`` holds the module and the dist-info of a package ``name`` with one entry point."""
    (root / f"{module}.py").write_text(text)
    info = root / f"{name}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{contract.ENTRY_POINTS}]\n{target}\n")


@pytest.fixture(scope="module")
def plugin(tmp_path_factory):
    root = tmp_path_factory.mktemp("site")
    _installed(root, "toyplug", "toyplug", PLUGIN, "test-toy = toyplug")
    _installed(root, "brokenplug", "brokenplug", BROKEN, "broken-system = brokenplug")
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON",
               PYTHONPATH=os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return root, env


def _cli(env, *args, cwd=None):
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=600, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr


def test_the_command_line_runs_fli_a_scan_and_an_export_on_a_plugins_system(plugin, tmp_path):
    from test_toy_system import SPEC

    _root, env = plugin
    p_y = (2 * 0.5 - 0.3 ** 2 - (1.5 * 0.2) ** 2) ** 0.5  # (on H = E = 1/2)
    code, out, err = _cli(env, "fli", "--system", "test-toy", "--state", f"0.3,0.2,0,{p_y!r}", "--param", "w=1.5",
                          "--param", "E=0.5", "--until", "50", "--step", "0.05", "--method", "tangent", "--json")
    assert code == 0, err
    one = json.loads(out)
    assert one["status"] == "ok" and one["fli"] < 2  # (two harmonic oscillators: regular)

    spec = tmp_path / "toy_map.toml"
    spec.write_text(SPEC)
    code, out, err = _cli(env, "scan", spec, "--out", tmp_path / "runs", "--no-plots")
    assert code == 0, err
    journal = tmp_path / "runs" / "toy_map.mcap"
    code, out, err = _cli(env, "export", journal, "--format", "netcdf", "--out", tmp_path / "toy.nc")
    assert code == 0 and (tmp_path / "toy.nc").exists(), err

    # this process reads the plugin's journal once the system is registered here too
    from test_toy_system import TOY
    contract.register(TOY)
    try:
        ds = read_dataset(journal)
        assert ds.system.name == "test-toy" and ds.meta["param_names"] == ["w", "E"] and ds.n_orbits == 9
        assert np.all(ds.status == 0) and np.all(ds.classification() == "regular")
    finally:
        contract.unregister(TOY.name)


def test_a_broken_plugin_is_named_where_its_system_is_asked_for_and_harms_no_other(plugin):
    _root, env = plugin
    code, out, err = _cli(env, "fli", "--system", "broken-system", "--state", "0,0.1,0.3,0", "--until", "10")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "unknown system 'broken-system'" in err and "the plugin 'broken-system' did not load (ImportError" in err
    code, out, err = _cli(env, "fli", "--system", "henon-heiles", "--state", "0,0.1,0.3,0", "--until", "10", "--json")
    assert code == 0 and json.loads(out)["status"] == "ok", err
