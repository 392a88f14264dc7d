"""The tables of the docs that restate code are the registries' and the parser's own
(``tools.docs_tables``; the site is built with them made afresh, and the pages' copies must not
be stale)."""
import argparse

from tools import docs_tables


def test_the_pages_hold_the_current_tables():
    assert docs_tables.main([]) == 0, "a generated table is stale: python -m tools.docs_tables --write"


def test_every_command_has_its_options_table():
    text = (docs_tables.ROOT / "docs" / "cli.md").read_text()
    from nonschw_ti.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert {f"<!-- generated: cli-{name} -->" for name in sub.choices} <= set(text.splitlines())


def test_a_table_follows_the_registry():
    """A registered scheme appears in the schemes table with its order and stage count."""
    from nonschw_ti.integrators.schemes import SCHEMES

    rows = docs_tables.schemes_table().splitlines()[2:]
    assert [r.split(" | ")[0].strip("| `") for r in rows] == list(SCHEMES)
    assert rows[1].split(" | ")[1:3] == [str(SCHEMES["S4"].order), str(SCHEMES["S4"].n_stages)]


def test_the_default_column_reads_the_stated_default():
    p = argparse.ArgumentParser()
    a = p.add_argument("--x", type=float, default=None, help="a thing (default: all cores)")
    b = p.add_argument("--y", action="store_true", help="a switch")
    c = p.add_argument("--z", type=float, default=0.25, help="a number")
    assert [docs_tables._default(a), docs_tables._default(b), docs_tables._default(c)] == ["all cores", "off", "0.25"]
    assert docs_tables._meaning(a) == "a thing"
