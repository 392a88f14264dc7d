"""``bench --map``: what refinement saves on ``map_Q_k0``, and what it costs in accuracy.

Two shipped presets of ``map_Q_k0`` (alpha = 3/2, tau = 2e6, two-particle FLI):

- ``full``: the dense 256 x 256 map, every cell an orbit;
- ``refined``: the same grid refined from a 32 x 32 start (``scan.refine``), the same reading
  (the final FLI, no early stop), so that every cell can be compared with the dense map's.

Each runs as a fresh ``nonschw-ti scan`` into ``OUT/NAME-PRESET/``; a folder that already holds
the complete journal is reused as it is (its tiles' own times are reported, so a rerun measures
the same run). Reported: the orbits computed, the orbit-steps (sum of ``steps``) and the tiles'
wall time of each; the share of the dense map's cells on which the refined map has the same class
(FLI >= threshold, final reading), every differing cell with both FLIs, and the share of the dense
map's orbit-steps that the refined one took. ``--atlas`` runs the 1024 x 1024 ``atlas`` preset
(refined, with the early stop) and reports its time, the orbits computed and the cells filled.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SPEC = "map_Q_k0"
#: The targets of the issue: same class on >= 99 % of the cells, <= 25 % of the orbit-steps,
#: the 1024^2 atlas in <= 45 min on 2 cores.
AGREE_TARGET = 0.99
STEPS_TARGET = 0.25
ATLAS_TARGET_S = 45 * 60
TIMEOUT_S = 6 * 3600


def _scan(preset: str, out: Path) -> dict:
    """Run (or reuse) ``scan map_Q_k0 --preset PRESET`` in a fresh process; its JSON and wall."""
    folder = out / f"{SPEC}-{preset}"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    argv = [sys.executable, "-m", "nonschw_ti", "scan", SPEC, "--preset", preset, "--out", str(folder), "--json",
            "--resume"]
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    if done.returncode != 0:
        raise RuntimeError(f"scan {SPEC} --preset {preset} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result["process_wall_s"] = time.perf_counter() - t0
    return result


def _facts(path) -> dict:
    """Orbits computed, orbit-steps and the tiles' wall time of a stored map."""
    from ..scan import read_dataset

    ds = read_dataset(path)
    return {"dataset": ds, "computed": int(ds.computed.sum()), "cells": ds.n_orbits,
            "orbit_steps": int(ds.steps[ds.computed].sum()), "tiles_wall_s": float(sum(ds.timing.values()))}


def compare_maps(refined, dense) -> dict:
    """Class agreement of a refined map with the dense map of the same grid (final reading)."""
    ca, cb = refined.classification(), dense.classification()
    differ = np.flatnonzero(ca != cb)
    names = [a["name"] for a in dense.axes]
    rows = [{"cell": int(o), **{n: float(dense.arrays[n][o]) for n in names}, "refined": str(ca[o]),
             "dense": str(cb[o]), "fli_refined": float(refined.fli[o]), "fli_dense": float(dense.fli[o]),
             "computed": bool(refined.computed[o])} for o in differ]
    return {"same_class": float(1.0 - differ.size / ca.size), "differing": rows}


def run_map_bench(out, *, atlas: bool = False) -> dict:
    out = Path(out)
    result = {"refined_vs_dense": None, "atlas": None, "targets": []}
    runs = {}
    for preset in ("full", "refined"):
        runs[preset] = {**_scan(preset, out), **_facts(out / f"{SPEC}-{preset}" / f"{SPEC}.mcap")}
    dense, refined = runs["full"], runs["refined"]
    agree = compare_maps(refined.pop("dataset"), dense.pop("dataset"))
    share = refined["orbit_steps"] / dense["orbit_steps"]
    result["refined_vs_dense"] = {"dense": dense, "refined": refined, **agree, "orbit_steps_share": share}
    result["targets"] += [
        {"target": f"refined 256^2 same class as dense (final reading) on >= {AGREE_TARGET:.0%} of the cells",
         "value": agree["same_class"], "met": agree["same_class"] >= AGREE_TARGET},
        {"target": f"refined 256^2 orbit-steps <= {STEPS_TARGET:.0%} of the dense map's", "value": share,
         "met": share <= STEPS_TARGET}]
    if atlas:
        run = {**_scan("atlas", out), **_facts(out / f"{SPEC}-atlas" / f"{SPEC}.mcap")}
        ds = run.pop("dataset")
        run["filled_share"] = float(ds.filled.mean())
        result["atlas"] = run
        result["targets"].append({"target": f"atlas 1024^2 in <= {ATLAS_TARGET_S / 60:.0f} min",
                                  "value": run["tiles_wall_s"], "met": run["tiles_wall_s"] <= ATLAS_TARGET_S})
    return result


def format_map_bench(result: dict) -> str:
    r = result["refined_vs_dense"]
    lines = [f"{SPEC}: dense 256^2 (preset full) against refined 256^2 (preset refined), final reading",
             f"{'map':8} {'cells':>8} {'computed':>9} {'orbit-steps':>13} {'tiles wall s':>12}"]
    for name in ("dense", "refined"):
        x = r[name]
        lines.append(f"{name:8} {x['cells']:8d} {x['computed']:9d} {x['orbit_steps']:13.4e} {x['tiles_wall_s']:12.1f}")
    lines += [f"same class on {r['same_class']:.4%} of the cells; orbit-steps {r['orbit_steps_share']:.1%} of the "
              f"dense map's; {len(r['differing'])} cells differ:"]
    for d in r["differing"]:
        where = ", ".join(f"{k} = {d[k]:.6g}" for k in d if k not in ("cell", "refined", "dense", "fli_refined",
                                                                        "fli_dense", "computed"))
        lines.append(f"  cell {d['cell']:6d} ({where}): refined {d['refined']} (FLI {d['fli_refined']:.3f}, "
                     f"{'computed' if d['computed'] else 'filled'}), dense {d['dense']} (FLI {d['fli_dense']:.3f})")
    if result.get("atlas"):
        a = result["atlas"]
        lines.append(f"atlas 1024^2: {a['computed']} orbits computed of {a['cells']} cells "
                     f"({a['computed'] / a['cells']:.1%}), {a['filled_share']:.1%} filled, tiles wall "
                     f"{a['tiles_wall_s']:.0f} s")
    lines += ["", "targets:"]
    for t in result["targets"]:
        lines.append(f"  {'met' if t['met'] else 'NOT met':7} {t['target']}: {t['value']:.4g}")
    return "\n".join(lines)
