"""The tables of the docs that restate code, made from the registries: the schemes
(``integrators.schemes.SCHEMES``), the indicator methods and their outputs
(``indicators.REGISTRY``, ``indicators.declared_outputs``) and each command's options (the
command line's own parser, so a table says what ``--help`` says).

A page holds a generated table between two comments:

    <!-- generated: schemes -->

    | name | order | ... |

    <!-- /generated -->

The site is built with the tables made afresh (this module is an mkdocs hook, ``on_page_markdown``),
so a built page always shows the code it is built from; the pages keep a copy, so that they read
the same in a checkout, and ``--check`` (a test) says when that copy is stale:

    python -m tools.docs_tables            check every page; exit 1 if a table differs
    python -m tools.docs_tables --write    write the tables into the pages
"""
from __future__ import annotations

import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs/*.md")
BLOCK = re.compile(r"(<!-- generated: ([\w-]+) -->\n)(.*?)(<!-- /generated -->)", re.S)


def _package():
    if str(ROOT) not in sys.path:  # (mkdocs loads a hook by its path)
        sys.path.insert(0, str(ROOT))
    import nonschw_ti

    return nonschw_ti


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(head: tuple, rows: list) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def schemes_table() -> str:
    _package()
    from nonschw_ti.integrators.schemes import SCHEMES

    return _table(("name", "order", "stages", "citation"),
                  [(f"`{s.name}`", s.order, s.n_stages, s.citation) for s in SCHEMES.values()])


def _reading(out) -> str:
    if out.chaotic is None:
        return ""
    sign = "≥" if out.chaotic == "above" else "≤"
    return f"chaotic where {sign} {out.threshold:g}"


def methods_table() -> str:
    _package()
    from nonschw_ti.indicators import REGISTRY

    rows = []
    for ind in REGISTRY.values():
        names = f"`{ind.name}`" + "".join(f", `{a}`" for a in ind.aliases)
        reads = next((o for o in ind.outputs if o.chaotic is not None), None)
        rows.append((names, ind.role, ", ".join(f"`{o.name}`" for o in ind.outputs),
                     f"`{reads.name}` {_reading(reads)}" if reads is not None and ind.role == "carrier" else "",
                     ind.lanes if ind.role == "carrier" else "", ind.summary))
    return _table(("method", "role", "outputs", "a map reads", "lanes", "what it computes"), rows)


def outputs_table() -> str:
    _package()
    from nonschw_ti.indicators import declared_outputs

    rows = [(f"`{o.name}`", o.long_name, "" if o.units is None else f"`{o.units}`", o.field, _reading(o),
             "yes" if o.history else "", o.since) for o in declared_outputs().values()]
    return _table(("output", "long name", "units", "journal field", "reading", "history column", "since"), rows)


def _default(action) -> str:
    """The default of an option as its help states it ("(default X)"), else as argparse holds it."""
    stated = re.search(r"\(default:? ([^()]*(?:\([^()]*\)[^()]*)*)\)", action.help or "")
    if stated:
        return stated.group(1).strip()
    if action.nargs == 0:
        return "off"
    if action.default is None:
        return "none" if action.option_strings else "required"
    if isinstance(action.default, (list, tuple)):
        return " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in action.default)
    return f"{action.default:g}" if isinstance(action.default, float) else str(action.default)


def _meaning(action) -> str:
    text = re.sub(r"\s*\(default:? [^()]*(?:\([^()]*\)[^()]*)*\)", "", action.help or "").strip()
    if action.choices and action.metavar is None and action.option_strings:
        text += f" ({', '.join(map(str, action.choices))})"
    return text


def command_table(name: str) -> str:
    _package()
    from nonschw_ti.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    rows = []
    for action in sub.choices[name]._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if action.option_strings:
            option = max(action.option_strings, key=len)
            if action.nargs != 0:
                option += f" {action.metavar or action.dest.upper()}"
        else:
            option = action.metavar or action.dest.upper()
        rows.append((f"`{option}`", _cell(_default(action)), _meaning(action)))
    return _table(("option", "default", "meaning"), rows)


def make(name: str) -> str:
    """The table called ``name`` (schemes, methods, outputs, or cli-COMMAND)."""
    if name.startswith("cli-"):
        return command_table(name[4:])
    tables = {"schemes": schemes_table, "methods": methods_table, "outputs": outputs_table}
    if name not in tables:
        raise KeyError(f"no generated table called {name!r}")
    return tables[name]()


def fill(text: str) -> str:
    """``text`` with every generated table made afresh."""
    return BLOCK.sub(lambda m: m.group(1) + "\n" + make(m.group(2)) + "\n" + m.group(4), text)


def on_page_markdown(markdown: str, **_) -> str:  # the mkdocs hook
    return fill(markdown)


def pages() -> list[pathlib.Path]:
    return sorted({p for pattern in PAGES for p in ROOT.glob(pattern)})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.docs_tables", description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="write the tables into the pages")
    args = ap.parse_args(argv)
    stale = []
    for page in pages():
        text = page.read_text()
        new = fill(text)
        if new != text:
            stale.append(page.relative_to(ROOT))
            if args.write:
                page.write_text(new)
    for page in stale:
        print(f"{page}: {'written' if args.write else 'a generated table is stale (--write makes it anew)'}")
    return 0 if args.write or not stale else 1


if __name__ == "__main__":
    sys.exit(main())
