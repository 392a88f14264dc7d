"""The paper's commands: ``claims`` and ``reproduce``, each parser beside its command."""
from __future__ import annotations

import argparse
import json
import sys

from .common import (
    cells,
    add_style,
    count,
)


def figure_list(text: str) -> list[str]:
    """--figures: comma-separated labels, at least one (an empty selection would judge nothing
    and pass); unknown labels are refused by ``report.check_figures`` with the known ones."""
    figures = [f.strip() for f in text.split(",") if f.strip()]
    if not figures:
        raise argparse.ArgumentTypeError(f"{text!r} names no figure; give labels such as 6a,8b,3, or leave "
                                         "--figures out for all")
    return figures


def claims_parser(sub) -> None:
    p = sub.add_parser("claims", help="judge every caption claim of the paper on the shipped specs' scans")
    p.add_argument("--preset", choices=("quick", "full"), default="quick", metavar="NAME",
                   help="the specs' preset: quick or full (default quick)")
    p.add_argument("--out", default="runs", metavar="DIR",
                   help="where the journals are reused or written (default ./runs)")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="write DIR/reproduction.md and its figures there instead; '' writes no page; --docs docs "
                        "renews the site's report in a checkout (default: the --out folder)")
    p.add_argument("--threads", type=count, default=None, metavar="N", help="CPU threads (default: all cores)")
    p.add_argument("--figures", type=figure_list, default=None, metavar="LIST",
                   help="only these figures' claims and statements, comma-separated, e.g. 6a,8b,3; an unknown "
                        "label is refused with the known ones (default: all)")
    p.add_argument("--phase-space", type=cells, default=None, metavar="N",
                   help="the cells per axis of each statement panel's phase-space map over its allowed section; 0 "
                        "judges the statements on the drawn orbits only (default: 32 with quick, 128 with full)")
    p.add_argument("--investigate", action="store_true",
                   help="scan the window of every claim that does not reproduce again, one change at a time: "
                        "sigma/2, S6-KahanLi, alpha = 3/2, tangent FLI, w = 1e7, REM, SALI, the paper's other r0, "
                        "E +- 5e-4, L +- 0.1 (11 window points with quick, 21 with full); the shipped scan keeps its "
                        "readings at w/8 ... w/2 (the points still changing class)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=cmd_claims)


def cmd_claims(args) -> int:
    from ..paper import report

    log = (lambda msg: print(f"nonschw-ti claims: {msg}", file=sys.stderr))
    rep = report.build(args.preset, args.out, investigate_failures=args.investigate, threads=args.threads,
                       show_progress=not args.json, log=log, figures=args.figures, grid=args.phase_space)
    docs = args.out if args.docs is None else args.docs  # (never a tracked file unless asked for)
    page = (report.write_page(rep["claims"], rep["datasets"], docs, statement_rows=rep["statements"],
                              investigations=rep["investigations"], measured=rep["measured"]) if docs else None)
    if args.json:
        print(json.dumps({**report.public(rep), "page": str(page) if page else None}))
        return 0
    for r in rep["claims"]:
        found = ", ".join(f"{a:.4g}..{b:.4g}" for a, b in zip(r["found"][::2], r["found"][1::2])) or "none"
        print(f"Fig. {r['figure']:4} {r['axis']} {r['side']} {r['paper_value']:g} -> {r['to']}: "
              f"{r['verdict']} (transitions near: {found})")
    for r in rep["investigations"]:
        print(f"  why Fig. {r['figure']}: {r['summary']}")
    for r in rep["statements"]:
        frac = ", ".join(f"{p['chaotic']}/{p['classified']}" for p in r["panels"])
        maps = "; ".join(f"{f['fraction']:.2f} [{f['low']:.2f}, {f['high']:.2f}]" for f in r["fractions"])
        print(f"Fig. {r['figure']:5} {r['trend']} along {r['axis']}: {r['verdict']}"
              + (f" (chaotic fraction per panel: {maps}; the drawn orbits: {frac}, {r['seven_orbit_verdict']})" if maps
                 else f" (chaotic per panel: {frac})"))
    if page:
        print(f"page written to {page}")
    return 0


def reproduce_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the shipped paper-figure specs and write every figure")
    p.add_argument("figure", metavar="FIG",
                   help="a spec name (fig06a), a prefix (fig06 runs fig06a and fig06b), or all (every figure spec "
                        "fig01a ... fig14b, not the maps)")
    p.add_argument("--preset", choices=("quick", "full"), default="quick", metavar="NAME",
                   help="the specs' preset: quick or full (default quick)")
    p.add_argument("--out", default="figures", metavar="DIR", help="output folder (default ./figures)")
    p.add_argument("--arch", default="cpu", metavar="ARCH", help="Taichi backend: cpu or cuda (default cpu)")
    p.add_argument("--threads", type=count, default=None, metavar="N", help="CPU threads (default: all cores)")
    p.add_argument("--no-plots", action="store_true", help="write the MCAP and .rrd only")
    add_style(p)
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args) -> int:
    from ..paper import reproduce

    log = (lambda msg: print(f"nonschw-ti reproduce: {msg}", file=sys.stderr))
    rows = reproduce.reproduce(args.figure, preset=args.preset, out_dir=args.out, arch=args.arch, threads=args.threads,
                     plots=not args.no_plots, show_progress=not args.json, log=log, style=args.style)
    print(json.dumps(rows) if args.json else reproduce.format_table(rows))
    return 0
