"""Building kernels: once per process and configuration, before any work, said on the build
logger and by the command line; a scan builds one kernel for all its tiles; the kernels hold
their code once (the AST that Taichi's front end walks grows with what a kernel computes)."""
import logging
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti import _taichi
from nonschw_ti.api import BUILD_LOG, propagate
from nonschw_ti.engine import kernel as engine_kernel
from nonschw_ti.engine.kernel import KernelConfig, describe, is_built
from nonschw_ti.integrators.schemes import SCHEMES
from nonschw_ti.system.contract import get_system
from nonschw_ti.scan import parse_spec, read_dataset, run_scan

from conftest import fig6a_batch, fig6a_spec


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.records = []

    def emit(self, record):
        self.records.append(record)


@pytest.fixture
def build_records():
    handler, level = _Records(), BUILD_LOG.level
    BUILD_LOG.addHandler(handler)
    BUILD_LOG.setLevel(logging.INFO)
    try:
        yield handler.records
    finally:
        BUILD_LOG.removeHandler(handler)
        BUILD_LOG.setLevel(level)


def test_a_kernel_is_built_once_before_any_work_and_said(build_records):
    state, params, status = fig6a_batch(3)
    opts = dict(indicator="two-particle", dj_stride=7, status=status, lanes=2)
    engine_kernel._built.clear()  # (as in a fresh process)
    first = propagate(state, params, 4.0, 50, **opts)
    second = propagate(state, params, 4.0, 50, **opts)
    assert first.build_s > 0.0 and second.build_s == 0.0
    phases = [(r.phase, r.kernel) for r in build_records]
    what = "two-particle FLI, S4, 2 lanes"
    assert phases == [("start", what), ("done", what)]
    assert build_records[1].seconds == first.build_s
    # the build launch changed nothing: both runs give the same bits
    for a, b in ((first.state, second.state), (first.fli, second.fli), (first.max_dJ, second.max_dJ),
                 (first.final_dJ, second.final_dJ), (first.steps, second.steps)):
        np.testing.assert_array_equal(a, b)


def test_a_run_of_no_steps_builds_and_changes_nothing():
    state, params, status = fig6a_batch(2)
    res = propagate(state, params, 4.0, 0, indicator="tangent", status=status)
    np.testing.assert_array_equal(res.state, state)
    assert (res.steps == 0).all()
    assert is_built(KernelConfig(scheme=SCHEMES["S4"], indicator="tangent", lanes=1))


def test_describe_names_what_a_kernel_computes():
    s4, s8 = SCHEMES["S4"], SCHEMES["S8-KahanLi"]
    assert describe(KernelConfig(scheme=s4, lanes=8)) == "orbits, S4, 8 lanes"
    assert describe(KernelConfig(scheme=s8, fused=True, indicator="tangent", section=True, lanes=1,
                                 stop_at_threshold=True, system=get_system().kernel_for(alpha=1.5))
                    ) == "tangent FLI, S8-KahanLi fused, alpha 1.5, sections, stop at FLI, 1 lane"


def test_a_scan_builds_one_kernel_for_all_its_tiles(tmp_path, build_records):
    """On the suite's threads, tiles of 5, 5 and 2 orbits at the default lane choice would once
    have taken 2 lanes and 1 (two kernels); the run's one lane count is that of a full tile."""
    spec = parse_spec(fig6a_spec(2e4, num=12))
    env_lanes = os.environ.pop("NONSCHW_TI_LANES", None)
    try:
        engine_kernel._built.clear()
        out = run_scan(spec, tmp_path / "a", tile_size=5, show_progress=False)
    finally:
        if env_lanes is not None:
            os.environ["NONSCHW_TI_LANES"] = env_lanes
    built = [r.kernel for r in build_records if r.phase == "done"]
    assert built == ["two-particle FLI, S4, 2 lanes"] and out.build_s > 0.0 and out.tiles_run == 3
    one = run_scan(spec, tmp_path / "b", tile_size=12, show_progress=False)
    np.testing.assert_array_equal(read_dataset(out.mcap).fli, read_dataset(one.mcap).fli)


def test_the_command_line_says_which_kernel_it_builds(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", NONSCHW_TI_LANES="1")
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "400"], capture_output=True,
                         text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and re.fullmatch(r"nonschw-ti orbit: building kernel \(orbits, S4, 1 lane\) \.\.\. "
                                            r"\d+\.\d s", lines[0]), out.stderr
    quiet = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "400", "--json"],
                           capture_output=True, text=True, env=env, timeout=600)
    assert quiet.returncode == 0 and quiet.stderr == ""


def _ast_nodes(config) -> int:
    """AST nodes Taichi's front end visits to build ``config``'s kernel (a fresh build)."""
    from taichi.lang.ast import ast_transformer_utils as utils

    count = [0]
    original = utils.Builder.__call__

    def counting(self, ctx, node):
        count[0] += 1
        return original(self, ctx, node)

    state, params, status = fig6a_batch(config.lanes)
    utils.Builder.__call__ = counting
    try:
        engine_kernel._cache.pop(config.key, None)
        engine_kernel._built.discard(config.key)
        propagate(state, params, 4.0, 0, status=status, indicator=config.indicator, lanes=config.lanes,
                  **dict(config.system.options))
    finally:
        utils.Builder.__call__ = original
    return count[0]


def test_a_kernel_holds_its_code_once_whatever_the_lane_count():
    """Lanes are vector values: 8 lanes cost the front end about what one lane costs (the bit
    casts of lanemath are the only per-lane code left in a step), and the two-particle kernel is
    not twice the plain one."""
    s4 = SCHEMES["S4"]
    one = _ast_nodes(KernelConfig(scheme=s4, indicator="two-particle", lanes=1))
    eight = _ast_nodes(KernelConfig(scheme=s4, indicator="two-particle", lanes=8))
    plain = _ast_nodes(KernelConfig(scheme=s4, lanes=1))
    assert eight < 1.3 * one, (one, eight)  # (measured: 10 970 and 9 136 nodes; before: 28 533 at 8 lanes)
    assert one < 1.15 * plain, (plain, one)


def test_taichi_notes_source_positions_briefly_but_reports_errors_in_full():
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    assert _taichi.BRIEF_POSITIONS and ASTTransformerContext.get_pos_info._nonschw_brief

    @_taichi.ti.kernel
    def broken() -> _taichi.ti.f64:
        return undefined_name + 1.0  # noqa: F821

    with pytest.raises(Exception) as err:
        broken()
    text = str(err.value)
    assert "undefined_name" in text and "^" in text  # the full message, with its caret line
