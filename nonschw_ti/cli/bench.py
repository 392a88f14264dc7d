"""``bench``: its parser beside its command."""
from __future__ import annotations

import argparse
import json
import pathlib

from ..errors import NonschwError
from ..files import check_folder
from .common import (
    count,
    finite,
)


def _positive_int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid list of orbit counts: {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"orbit counts must be >= 1: {text!r}")
    return values


def bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="orbit-steps per second of the kernels (literal, fused; 1 and all threads)")
    p.add_argument("--orbits", type=_positive_int_list, default=[2, 64, 4096], metavar="N,N,...",
                   help="batch sizes of the kernel rates (default 2,64,4096)")
    p.add_argument("--steps", type=count, default=40000, metavar="N",
                   help="S4 steps per orbit of the 64-orbit batch; the other batches do the same number of "
                        "orbit-steps")
    p.add_argument("--threads", type=count, default=None, metavar="N",
                   help="the 'all threads' count (default: all cores)")
    p.add_argument("--numpy-steps", type=count, default=200, metavar="N",
                   help="steps of the NumPy reference (64 orbits)")
    p.add_argument("--quick", action="store_true",
                   help="keep the kernel rates, the NumPy reference and the C baseline; skip the compile-time, "
                        "accuracy, FLI-cost, end-to-end and time-transformation parts")
    p.add_argument("--baseline", metavar="SCRIPT", default=None,
                   help="run sh SCRIPT and compare with the one-thread rates of the JSON line it prints last")
    from ..bench import PEERS

    p.add_argument("--peer", choices=PEERS, default=None, metavar="NAME",
                   help=f"run a peer integrator on the fig06a quick points as well ({', '.join(PEERS)}: the "
                        "'peer' extra)")
    p.add_argument("--peer-until", type=finite, default=None, metavar="W",
                   help="the end time in w of the peer comparison (ours at alpha = 0 and the peer), and its tau end "
                        "at alpha = 3/2 (default 2e6)")
    p.add_argument("--peer-chunk", type=finite, default=None, metavar="DW",
                   help="how often in w the peer's run checks the distance and pulls the neighbour back "
                        "(default 1000)")
    p.add_argument("--compile", action="store_true",
                   help="measure the compile times (cold and warm, fresh processes) even with --quick")
    mode = p.add_mutually_exclusive_group()  # (each runs alone: one would silently win)
    mode.add_argument("--startup", action="store_true",
                   help="only the cost of a fresh command: each quick spec, orbit and fli as new processes with an "
                        "empty and with a warm kernel cache, and heyoka's fresh processes when it is installed")
    mode.add_argument("--map", action="store_true",
                   help="only refinement: the dense and the refined 256 x 256 map_Q_k0 (presets full and refined) "
                        "as fresh scans into --out, complete journals reused; class agreement, every differing "
                        "cell, orbit-steps")
    mode.add_argument("--trust", action="store_true",
                      help="only the checks of a map's convergence: the full fig06a scan (141 orbits) with and without "
                           "checkpoints, and extended from w = 2e6 to 4e6 against the direct run (fresh processes)")
    p.add_argument("--atlas", action="store_true", help="with --map: also the 1024 x 1024 map_Q_k0 --preset atlas")
    p.add_argument("--out", default=None, metavar="DIR", help="with --map: the folder of the maps' journals (required)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    from .. import bench

    if args.atlas and not args.map:
        raise NonschwError("--atlas goes with --map")
    if args.startup or args.map or args.trust:  # (the kernel rates' options, which these modes would ignore)
        rates = {"--quick": args.quick, "--baseline": args.baseline is not None, "--peer": args.peer is not None,
                 "--peer-until": args.peer_until is not None, "--peer-chunk": args.peer_chunk is not None,
                 "--compile": args.compile}
        ignored = [flag for flag, on in rates.items() if on]
        if ignored:
            raise NonschwError(f"{ignored[0]} is an option of the kernel rates; "
                               f"--{'startup' if args.startup else 'map' if args.map else 'trust'} runs alone")
    if args.map:
        if args.out is None:
            raise NonschwError("bench --map needs --out DIR (the maps' journals are kept there and reused)")
        check_folder(args.out)
        result = bench.run_map_bench(args.out, atlas=args.atlas)
        print(json.dumps(result) if args.json else bench.format_map_bench(result))
        return 0
    if args.out is not None:
        raise NonschwError("--out goes with --map")
    if args.trust:
        result = bench.run_trust_bench()
        print(json.dumps(result) if args.json else bench.format_trust_bench(result))
        return 0
    if args.startup:
        result = bench.run_startup()
        print(json.dumps(result) if args.json else bench.format_startup(result))
        return 0
    if args.baseline is not None and not pathlib.Path(args.baseline).is_file():
        raise NonschwError(f"--baseline {args.baseline}: no such script")
    for flag, value in (("--peer-until", args.peer_until), ("--peer-chunk", args.peer_chunk)):
        if value is not None and not value > 0:
            raise NonschwError(f"{flag} {value!r} must be > 0")
    result = bench.run_bench(orbits=args.orbits, steps=args.steps, threads=args.threads, numpy_steps=args.numpy_steps,
                             extended=not args.quick, baseline=args.baseline, peer=args.peer,
                             peer_until=args.peer_until, peer_chunk=args.peer_chunk,
                             compile_times=True if args.compile else None)
    print(json.dumps(result) if args.json else bench.format_table(result))
    return 0
