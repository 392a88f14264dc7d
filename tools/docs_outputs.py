"""The console blocks of README.md and docs/*.md, run as a user would run them: each line
``$ nonschw-ti ARGS`` of a fenced ``console`` or ``text`` block runs in a scratch folder (the
block's commands in order, in one folder), and its output (stdout and stderr together) is
compared with the lines shown under it, or written in their place.

    python -m tools.docs_outputs            check every block; exit 1 if one differs
    python -m tools.docs_outputs --write    run every block and write its output into the page

The blocks of a page run in order in one scratch folder (a later block may read what an
earlier one wrote). A command shown without output is not run. A comment on the line before a
block's fence says how to take it:

    <!-- docs-output: skip (REASON) -->      shown, not run (a viewer, a GPU, minutes of work)
    <!-- docs-output: rtol=1e-3 (REASON) -->  numbers agree to this relative tolerance

What is compared: the words of each line exactly (runs of spaces count as one), its numbers to
the block's ``rtol`` (default 1e-9: a result that changes is a stale page); the numbers of a line
that says how long something took (``wall``, ``building kernel``, ``steps/s``) and the values of
JSON keys ending in ``_s`` are not compared (machines differ). A shown line ``...`` stands for any
lines (a long table cut short). Paths under ``/tmp/readme_*`` are the scratch folder's.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pathlib
import re
import shlex
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs/*.md")
FENCE = re.compile(r"^```(console|text)\s*$")
DIRECTIVE = re.compile(r"^<!--\s*docs-output:\s*(.*?)\s*-->\s*$")
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
TIMING_LINE = re.compile(r"\bwall\b|building kernel|steps/s|\d s\)?$")
SCRATCH = re.compile(r"/tmp/readme_\w+")


@dataclasses.dataclass
class Command:
    line: int           # 0-based line of the "$ nonschw-ti" line in the page
    args: list          # the arguments after nonschw-ti
    shown: list         # the output lines shown under it


@dataclasses.dataclass
class Block:
    page: pathlib.Path
    start: int          # line of the opening fence
    commands: list
    skip: str | None = None
    rtol: float = 1e-9

    @property
    def name(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.start + 1}"


def pages() -> list[pathlib.Path]:
    return sorted({p for pattern in PAGES for p in ROOT.glob(pattern)})


def blocks(page: pathlib.Path) -> list[Block]:
    """The blocks of ``page`` that show a ``$ nonschw-ti`` command."""
    lines = page.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        if not FENCE.match(lines[i]):
            i += 1
            continue
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        body = lines[i + 1:end]
        if any(b.startswith("$ nonschw-ti") for b in body):
            block = Block(page, i, _commands(body, i + 1))
            directive = DIRECTIVE.match(lines[i - 1]) if i > 0 else None
            if directive:
                _apply(block, directive.group(1))
            out.append(block)
        i = end + 1
    return out


def _commands(body: list, first: int) -> list[Command]:
    out = []
    for k, text in enumerate(body):
        if text.startswith("$ "):
            words = shlex.split(text[2:], comments=True)
            out.append(Command(first + k, words[1:] if words and words[0] == "nonschw-ti" else None, []))
        elif out:
            out[-1].shown.append(text)
    return out


def _apply(block: Block, text: str) -> None:
    for part in (p.strip() for p in text.split(";")):
        if part.startswith("skip"):
            block.skip = part[4:].strip(" ()") or "shown only"
        elif part.startswith("rtol="):
            block.rtol = float(part.split("=", 1)[1].split()[0])


def run(block: Block, scratch: pathlib.Path) -> list[list[str]]:
    """Every command of the block, in order, in ``scratch``: its output lines, the scratch
    folder's path written back as the page's /tmp/readme_* path."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NONSCHW_TI_") and k != "PYTHONPATH"}
    env.update(TI_SKIP_VERSION_CHECK="ON", COLUMNS="100")  # (a user's defaults: no test settings)
    shown_paths = {m for c in block.commands for m in SCRATCH.findall(" ".join(c.args or []))}
    outs = []
    for command in block.commands:
        if command.args is None or not command.shown:  # (not ours, or shown without its output)
            outs.append(command.shown)
            continue
        args = [_to_scratch(a, shown_paths, scratch) for a in command.args]
        proc = subprocess.run([sys.executable, "-m", "nonschw_ti", *args], cwd=scratch, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=900)
        text = proc.stdout.replace(str(pathlib.Path(sys.executable).parent) + os.sep, "")  # (the venv's bin/)
        for shown in shown_paths:
            text = text.replace(str(scratch / pathlib.Path(shown).name), shown)
        outs.append(text.rstrip("\n").splitlines())
    return outs


def _to_scratch(arg: str, shown_paths: set, scratch: pathlib.Path) -> str:
    for shown in shown_paths:
        arg = arg.replace(shown, str(scratch / pathlib.Path(shown).name))
    return arg


def differences(block: Block, outputs: list) -> list[str]:
    """Where the outputs differ from the lines shown (empty: they agree)."""
    out = []
    for command, got in zip(block.commands, outputs):
        problem = _match(command.shown, got, block.rtol)
        if problem:
            out.append(f"{block.page.relative_to(ROOT)}:{command.line + 1}: $ nonschw-ti "
                       f"{' '.join(command.args or [])}: {problem}")
    return out


def _match(shown: list, got: list, rtol: float) -> str | None:
    if any(s.strip() == "..." for s in shown):  # each run of lines between the elisions, in order
        at = 0
        for part in _segments(shown):
            found = next((k for k in range(at, len(got) - len(part) + 1)
                          if all(_same_line(a, b, rtol) is None for a, b in zip(part, got[k:k + len(part)]))), None)
            if found is None:
                return f"the lines {part[:1]}... are not in the output"
            at = found + len(part)
        return None
    if len(shown) != len(got):
        return f"{len(got)} lines of output, {len(shown)} shown:\n" + "\n".join(got)
    for a, b in zip(shown, got):
        problem = _same_line(a, b, rtol)
        if problem:
            return problem + "\n" + "\n".join(got)
    return None


def _segments(shown: list) -> list:
    parts, part = [], []
    for s in shown:
        if s.strip() == "...":
            if part:
                parts.append(part)
            part = []
        else:
            part.append(s)
    return parts + ([part] if part else [])


def _same_line(shown: str, got: str, rtol: float) -> str | None:
    if shown.lstrip().startswith("{") and got.lstrip().startswith("{"):
        try:
            return _same_json(json.loads(shown), json.loads(got), rtol, "")
        except ValueError:
            pass
    words_a, nums_a = _split(shown)
    words_b, nums_b = _split(got)
    if words_a != words_b or len(nums_a) != len(nums_b):
        return f"shown {shown!r}, printed {got!r}"
    if TIMING_LINE.search(shown):
        return None
    for x, y in zip(nums_a, nums_b):
        if not _close(float(x), float(y), rtol):
            return f"shown {shown!r}, printed {got!r}"
    return None


def _split(line: str) -> tuple[list, list]:
    nums = NUMBER.findall(line)
    words = [" ".join(w.split()) for w in NUMBER.split(line)]
    return words, nums


def _close(x: float, y: float, rtol: float) -> bool:
    return x == y or (math.isfinite(x) and math.isfinite(y) and abs(x - y) <= rtol * max(abs(x), abs(y)))


def _same_json(a, b, rtol: float, where: str) -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{where or 'the object'}: keys {sorted(a)} shown, {sorted(b)} printed"
        for key in a:
            if key.endswith("_s"):  # (a time)
                continue
            problem = _same_json(a[key], b[key], rtol, f"{where}.{key}")
            if problem:
                return problem
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} items shown, {len(b)} printed"
        for k, (x, y) in enumerate(zip(a, b)):
            problem = _same_json(x, y, rtol, f"{where}[{k}]")
            if problem:
                return problem
        return None
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return None if _close(float(a), float(b), rtol) else f"{where}: {a!r} shown, {b!r} printed"
    return None if a == b else f"{where}: {a!r} shown, {b!r} printed"


def write(block: Block, outputs: list) -> None:
    """Put the outputs under the block's commands in its page (a command whose shown lines elide
    with ``...`` keeps them)."""
    lines = block.page.read_text().splitlines()
    for command, got in sorted(zip(block.commands, outputs), key=lambda cg: -cg[0].line):
        if any(s.strip() == "..." for s in command.shown) or command.args is None:
            continue
        lines[command.line + 1:command.line + 1 + len(command.shown)] = got
    block.page.write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.docs_outputs", description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="write the outputs into the pages")
    parser.add_argument("only", nargs="*", help="PAGE or PAGE:LINE of the blocks to take (default: all)")
    args = parser.parse_args(argv)
    failed = 0
    for page in pages():
        if args.only and not any(o.split(":")[0] == str(page.relative_to(ROOT)) for o in args.only):
            continue
        for block, outputs in reversed(run_page(page)):  # (bottom up: a block written keeps the lines above)
            if args.only and not any(block.name.startswith(o) for o in args.only):
                continue
            if args.write:
                write(block, outputs)
                print(f"{block.name}: written")
                continue
            problems = differences(block, outputs)
            failed += bool(problems)
            print("\n".join(problems) if problems else f"{block.name}: as shown")
    return 1 if failed else 0


def run_page(page: pathlib.Path) -> list[tuple[Block, list]]:
    """Every block of ``page`` that is not skipped, run in order in one scratch folder, with its outputs."""
    with tempfile.TemporaryDirectory() as tmp:
        return [(block, run(block, pathlib.Path(tmp))) for block in blocks(page) if not block.skip]


if __name__ == "__main__":
    sys.exit(main())
