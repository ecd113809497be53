"""The ``icidr`` command: a thin dispatcher. Each part registers its own sub-commands.

``continuum/cli.py``, ``dem/cli.py`` and ``compare/cli.py`` each define
``register(subparsers)``; a sub-command's handler takes the parsed arguments and returns an
exit code (:mod:`icidr.errors`: 0 done/agrees, 1 disagrees, 2 bad case or option, 3 a run
or section failed, 130 interrupted). A bad case, argument or path ends with one line naming
the key, option or file (exit 2), never a traceback; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import os
import signal
import sys
import traceback
import warnings
from pathlib import Path

from icidr import errors
from icidr.case import CaseError, keys_markdown, load_case, packaged_case

PARTS = ("continuum.cli", "dem.cli", "compare.cli")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) instead of the usage block."""

    def error(self, message):
        self.exit(errors.BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} "
                                    "--help)\n")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (``--workers``, ``--repeats``, ``--ranks``)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed is an integer >= 1")
    return v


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


def add_dask_arg(p: argparse.ArgumentParser) -> None:
    """``--dask ADDRESS|local`` of every command that runs a DEM ensemble."""
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run each DEM repeat as a task on a Dask cluster (scheduler "
                   "address, or 'local' for a LocalCluster); default $ICIDR_DASK, else "
                   "local threads. Needs pip install 'icidr[dask]'")


def case_from_args(args):
    """The case named by ``args.case`` with ``args.overrides`` applied."""
    path = args.case
    if path and not path.endswith(".toml") and not Path(path).is_file() and "/" not in path \
            and os.sep not in path:  # a bare name is a packaged case (even beside a dir of it)
        path = packaged_case(path)
    return load_case(path or None, args.overrides)


def writable_dir(path, option: str = "--out") -> Path:
    """Create ``path`` if needed and check that files can be written there (else a
    CaseError naming the option: exit 2 before any run starts)."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        if not p.is_dir():
            raise NotADirectoryError(20, "not a directory", str(p))
        probe = p / f".icidr-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise CaseError(f"{option} {str(path)!r}: cannot write there: "
                        f"{e.strerror or e}") from None
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="icidr", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    k = sub.add_parser("keys", help="print every case key with its default (Markdown)")
    k.set_defaults(func=lambda a: print(keys_markdown()) or 0)
    for mod in PARTS:
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).register(sub)
    return parser


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    argv = [a for a in argv if a != "--debug"]
    errors.DEBUG = debug or os.environ.get("ICIDR_DEBUG", "") not in ("", "0")
    parser = build_parser()
    args = parser.parse_args(argv)
    old = {}
    try:  # a batch system's SIGTERM or a closed terminal: stop like Ctrl-C
        for s in (signal.SIGTERM, signal.SIGHUP):
            old[s] = signal.signal(s, _terminate_as_interrupt)
    except ValueError:  # not the main thread (called from a library user's thread)
        pass
    prog = f"icidr {args.command}"
    dask_env = os.environ.get("ICIDR_DASK")
    if getattr(args, "dask", None):  # every ensemble of this command goes to Dask
        os.environ["ICIDR_DASK"] = args.dask
    try:
        with warnings.catch_warnings():
            if not errors.DEBUG:  # numerical warnings of edge cases (1 repeat: no std)
                warnings.simplefilter("ignore", RuntimeWarning)
            return int(args.func(args) or 0)
    except CaseError as e:
        _debug_traceback()
        print(f"{prog}: error: {e}", file=sys.stderr)
        return errors.BAD_INPUT
    except errors.RunFailed as e:
        _debug_traceback()
        print(f"{prog}: failed: {e}", file=sys.stderr)
        return errors.FAILED
    except KeyboardInterrupt:
        _debug_traceback()
        print(f"{prog}: {errors.INTERRUPTED_MESSAGE}", file=sys.stderr)
        return errors.INTERRUPTED
    except BrokenPipeError:  # `icidr ... | head`: the reader has what it wanted
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return errors.OK
    except OSError as e:  # a file the user named or a full disk
        _debug_traceback()
        print(f"{prog}: error: {errors.os_error_line(e)}", file=sys.stderr)
        return errors.FAILED
    except Exception as e:  # a bug: still one line, the traceback with --debug
        _debug_traceback()
        print(f"{prog}: internal error: {type(e).__name__}: {e} (rerun with --debug for "
              "the traceback)", file=sys.stderr)
        return errors.FAILED
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if dask_env is None:
            os.environ.pop("ICIDR_DASK", None)
        else:
            os.environ["ICIDR_DASK"] = dask_env


def _debug_traceback() -> None:
    if errors.DEBUG:
        traceback.print_exc()


if __name__ == "__main__":
    sys.exit(main())
