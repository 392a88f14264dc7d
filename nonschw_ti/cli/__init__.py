"""Command line: a thin layer over the Python API.

Bad input exits with code 2 and one line naming the bad value (no traceback).

Each command is a pair of functions in one module, its parser beside it: ``orbits`` (orbit, fli,
section), ``scans`` (scan, compare), ``stored`` (export, export-rrd, plot, view, explore), ``paper`` (claims,
reproduce) and ``bench``; what they share is in ``common``. What a command needs beyond parsing
is imported when it runs (a fresh ``orbit`` does not import the scans, the products or the
benchmarks): ``from ..x import y`` inside each command.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading

from .._version import __version__
from ..engine import runtime
from ..errors import NonschwError
from . import bench, orbits, paper, scans, stored
from .common import Parser, build_lines

#: Each command's parser function, in the order ``--help`` lists the commands.
COMMANDS = (orbits.orbit_parser, orbits.fli_parser, orbits.section_parser, scans.scan_parser, scans.extend_parser,
            stored.export_parser, stored.export_rrd_parser, stored.plot_parser, stored.view_parser,
            stored.explore_parser, paper.reproduce_parser, paper.claims_parser, scans.compare_parser,
            scans.agree_parser, bench.bench_parser)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="nonschw-ti", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"nonschw-ti {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in COMMANDS:
        add(sub)
    for command in sub.choices.values():
        command.command = True
    return parser


def _os_fault(exc: OSError) -> str:
    """An operating system's refusal (disk full, file too large, permission, name too long, ...)
    in one line: what, and which file."""
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or type(exc).__name__}" + (f" (errno {exc.errno})" if exc.errno else "")


def main(argv: list[str] | None = None) -> int:
    for stream in (sys.stdout, sys.stderr):  # a path the terminal's encoding cannot show is escaped, not a crash
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    parser = build_parser()
    args = parser.parse_args(argv)
    if hasattr(signal, "SIGXFSZ") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file-size limit is then EFBIG, reported, not a kill
    try:
        runtime.choose_lanes(getattr(args, "lanes", None))  # (for this command only: reset below)
        with build_lines(args):
            return int(args.func(args) or 0)
    except NonschwError as exc:
        print(f"nonschw-ti {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nonschw-ti {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the machine refused: one line (what was already complete is kept)
        if exc.errno is None:
            raise
        print(f"nonschw-ti {args.command}: error: {_os_fault(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"nonschw-ti {args.command}: error: out of memory", file=sys.stderr)
        return 2
    finally:
        runtime.choose_lanes(None)
