"""``bench --trust``: what the checks of a map's convergence cost, in fresh processes.

On the full Fig. 6a scan (141 orbits, two-particle FLI, S4, sigma = 4; the quick one's 29 orbits
fill too few SIMD lanes and threads on an AVX-512 machine to tell 3 % from the noise) run as fresh
``nonschw-ti scan`` processes into a scratch folder:

- **checkpoints**: the map to w = T with ``[convergence] checkpoints = 4`` against the map without;
  the cost is the ratio of the tiles' stepping seconds (``kernel_s``), target <= 1.03; and the same
  for the map in proper time (alpha = 3/2, sigma = 0.04, tau = T), where each orbit passes every
  checkpoint on its own clock (the kernel keeps the reading there without a stop:
  ``propagate(marks=)``);
- **extend**: ``nonschw-ti extend`` of the map from T to 2T against the map run directly to 2T;
  both take the same orbit-steps from T to 2T, so the cost is the extended run's seconds per
  extra orbit-step over the direct run's seconds per orbit-step, target <= 1.05, and the two
  journals must have the same data digest (bit for bit).

The machine's speed drifts by a third within minutes here, so the runs are made in ``ROUNDS``
interleaved rounds and each case keeps its fastest (the least disturbed); read the ratios with the
machine's noise in mind all the same (``bench`` says "NOT met" for a ratio over its target,
whatever the cause).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The issue's targets: checkpoints <= 3 % of a map's time; extend <= 1.05x the direct run's cost
#: per extra orbit-step.
CHECKPOINTS_TARGET = 1.03
EXTEND_TARGET = 1.05
TIMEOUT_S = 1800
#: Interleaved rounds of the runs; each case keeps its fastest round.
ROUNDS = 3


def _command(args: list, cwd: Path) -> dict:
    """``nonschw-ti ARGS --json --no-plots`` as a fresh process; its JSON and the process' wall."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "nonschw_ti", *args, "--json", "--no-plots"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    if done.returncode != 0:
        raise RuntimeError(f"nonschw-ti {' '.join(args)} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    return {**json.loads(done.stdout.strip().splitlines()[-1]), "process_wall_s": time.perf_counter() - t0}


def _specs(folder: Path, spec_name: str, preset: str | None) -> tuple[float, float]:
    """Write the map (``plain.toml``), its twin with checkpoints (``checked.toml``) and the map to
    twice its end (``double.toml``) into ``folder``; returns (T, 2T) in w."""
    from ..scan import derive, find_spec, load_spec

    spec = load_spec(find_spec(spec_name), preset)
    if spec.until is None:
        raise ValueError(f"{spec_name}: bench --trust measures a map that runs to until (in w)")
    plain = derive(spec, "plain", f"{spec.name}, as bench --trust measures it")
    (folder / "plain.toml").write_text(plain.source)
    (folder / "checked.toml").write_text(plain.source.replace('name = "plain"', 'name = "checked"')
                                         + "\n[convergence]\ncheckpoints = 4\n")
    double = derive(spec, "plain", f"{spec.name}, as bench --trust measures it",
                    integrator={"until": 2 * spec.until})
    (folder / "double.toml").write_text(double.source)
    tau = derive(spec, "tau", f"{spec.name} in proper time, as bench --trust measures it",
                 integrator={"alpha": 1.5, "step": 0.04, "until_tau": spec.until})
    (folder / "tau.toml").write_text(tau.source)
    (folder / "tau_checked.toml").write_text(tau.source.replace('name = "tau"', 'name = "tau_checked"')
                                             + "\n[convergence]\ncheckpoints = 4\n")
    return spec.until, 2 * spec.until


def _fastest(runs: list) -> dict:
    """The run of least stepping time, with every round's stepping time."""
    best = min(runs, key=lambda r: r["kernel_s"])
    return {**best, "rounds_kernel_s": [r["kernel_s"] for r in runs]}


def run_trust_bench(spec_name: str = "fig06a", preset: str | None = "full", rounds: int = ROUNDS) -> dict:
    """The costs of checkpoints and of ``extend`` (module doc), with their targets."""
    from ..scan import read_dataset

    with tempfile.TemporaryDirectory(prefix="nonschw-trust-") as tmp:
        folder = Path(tmp)
        until, later = _specs(folder, spec_name, preset)
        cases = {"plain": ["scan", "plain.toml", "--out", "short{k}"],
                 "checked": ["scan", "checked.toml", "--out", "checked{k}"],
                 "tau": ["scan", "tau.toml", "--out", "tau{k}"],
                 "tau_checked": ["scan", "tau_checked.toml", "--out", "tau_checked{k}"],
                 "direct": ["scan", "double.toml", "--out", "direct{k}"],
                 "extended": ["extend", "short{k}/plain.mcap", "--until", repr(later), "--out", "extended{k}"]}
        runs = {name: [] for name in cases}
        for k in range(rounds):
            for name, args in cases.items():
                runs[name].append(_command([a.format(k=k) for a in args], folder))
        plain, checked, tau, tau_checked, direct, extended = (_fastest(runs[name]) for name in cases)
        # (the first round's journals, for the bits and the orbit-steps)
        short_ds, direct_ds, ext_ds = (read_dataset(folder / f"{name}0" / "plain.mcap")
                                       for name in ("short", "direct", "extended"))
        steps_direct = int(direct_ds.steps[direct_ds.computed].sum())
        steps_extra = steps_direct - int(short_ds.steps[short_ds.computed].sum())
        identical = direct_ds.digest == ext_ds.digest
    checkpoint_ratio = checked["kernel_s"] / plain["kernel_s"]
    tau_ratio = tau_checked["kernel_s"] / tau["kernel_s"]
    extend_ratio = (extended["kernel_s"] / max(1, steps_extra)) / (direct["kernel_s"] / max(1, steps_direct))
    targets = [
        {"target": f"checkpoints = 4 cost <= {CHECKPOINTS_TARGET - 1:.0%} of the map's stepping time",
         "value": checkpoint_ratio, "met": checkpoint_ratio <= CHECKPOINTS_TARGET},
        {"target": f"checkpoints = 4 in proper time (alpha = 3/2) cost <= {CHECKPOINTS_TARGET - 1:.0%} of the "
                   f"map's stepping time", "value": tau_ratio, "met": tau_ratio <= CHECKPOINTS_TARGET},
        {"target": f"extend T -> 2T per extra orbit-step <= {EXTEND_TARGET:g}x the direct run's per orbit-step",
         "value": extend_ratio, "met": extend_ratio <= EXTEND_TARGET},
        {"target": "extend T -> 2T bit-identical to the direct run (data digest)", "value": float(identical),
         "met": identical},
    ]
    return {"spec": spec_name, "preset": preset, "until": until, "later": later, "orbits": plain["orbits"],
            "plain": plain, "checked": checked, "tau": tau, "tau_checked": tau_checked, "direct": direct,
            "extended": extended, "tau_checkpoints_ratio": tau_ratio,
            "rounds": rounds, "orbit_steps_direct": steps_direct, "orbit_steps_extra": steps_extra,
            "checkpoints_ratio": checkpoint_ratio,
            "extend_ratio": extend_ratio, "identical": identical, "targets": targets}


def format_trust_bench(result: dict) -> str:
    r = result
    lines = [f"{r['spec']} (preset {r['preset'] or 'none'}): {r['orbits']} orbits to w = {r['until']:g}, "
             f"fresh processes, the fastest of {r['rounds']} interleaved rounds",
             f"{'run':34} {'stepping s':>11} {'process s':>10}"]
    for key, what in (("plain", f"map to {r['until']:g}"), ("checked", "the same with checkpoints = 4"),
                      ("tau", f"map to tau = {r['until']:g}, alpha 3/2"), ("tau_checked", "the same with checkpoints = 4"),
                      ("direct", f"map to {r['later']:g}"), ("extended", f"extend {r['until']:g} -> {r['later']:g}")):
        lines.append(f"{what:34} {r[key]['kernel_s']:11.2f} {r[key]['process_wall_s']:10.2f}")
    lines += [f"checkpoints: {r['checkpoints_ratio']:.3f}x the map's stepping time in w, "
              f"{r['tau_checkpoints_ratio']:.3f}x in proper time",
              f"extend: {r['orbit_steps_extra']:.4g} extra orbit-steps at {r['extend_ratio']:.3f}x the direct run's "
              f"cost per orbit-step; {'bit-identical' if r['identical'] else 'NOT bit-identical'} to it",
              "", f"targets (the fastest of {r['rounds']} rounds; a busy machine reads slower):"]
    for t in r["targets"]:
        lines.append(f"  {'met' if t['met'] else 'NOT met':7} {t['target']}: {t['value']:.4g}")
    return "\n".join(lines)
