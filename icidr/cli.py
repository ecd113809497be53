"""The ``icidr`` command: a thin dispatcher. Each part registers its own sub-commands.

``continuum/cli.py``, ``dem/cli.py`` and ``compare/cli.py`` each define
``register(subparsers)``; a sub-command's handler takes the parsed arguments and returns an
exit code. A bad case or bad argument ends with one line naming the key, the value and
what is allowed (exit 2), never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from icidr.case import CaseError, keys_markdown, load_case, packaged_case

PARTS = ("continuum.cli", "dem.cli", "compare.cli")


def add_case_args(p: argparse.ArgumentParser, *, optional: bool = False, default: str = ""):
    """CASE.toml (or a packaged case name), ``--set section.key=value``, ``--out DIR``."""
    if optional:
        p.add_argument("case", nargs="?", default=default,
                       help=f"case file or packaged case name (default: {default})")
    else:
        p.add_argument("case", help="case file (TOML) or name of a case in inputs/")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key, e.g. continuum.nz=201")
    p.add_argument("--out", default=None, help="output directory")


def case_from_args(args):
    """The case named by ``args.case`` with ``args.overrides`` applied."""
    path = args.case
    if path and not path.endswith(".toml"):
        path = packaged_case(path)
    return load_case(path or None, args.overrides)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="icidr", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    k = sub.add_parser("keys", help="print every case key with its default (Markdown)")
    k.set_defaults(func=lambda a: print(keys_markdown()) or 0)
    for mod in PARTS:
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CaseError as e:
        print(f"icidr: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("icidr: interrupted; finished outputs are kept, rerun to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
