"""The ``icidr`` command: a thin dispatcher. Each part registers its own sub-commands.

A part declares an entry point in the group ``icidr.commands`` (pyproject.toml:
``continuum = "continuum.cli:register"``, likewise ``dem``, ``compare``), a function
``register(subparsers)`` read through :mod:`importlib.metadata`, so this module imports no
part (a part that is not installed is skipped); the parts' shared argument helpers are in
:mod:`icidr.arguments`. A sub-command's handler takes the parsed arguments and returns an
exit code (:mod:`icidr.errors`: 0 done/agrees, 1 disagrees, 2 bad case or option, 3 a run
or section failed, 130 interrupted). A bad case, argument or path ends with one line naming
the key, option or file (exit 2), never a traceback; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import traceback
import warnings
from icidr import environment, errors, locks, plugins
from icidr.case import CaseError, keys_markdown

COMMANDS = plugins.COMMANDS  # entry-point group of the parts' register(subparsers)
ORDER = ("continuum", "dem", "compare")  # their commands' order in --help; others after


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) instead of the usage block."""

    def error(self, message):
        self.exit(errors.BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} "
                                    "--help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="icidr", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    k = sub.add_parser("keys", help="print every case key with its default (Markdown)")
    k.set_defaults(func=lambda a: print(keys_markdown()) or 0)
    for register in part_commands():
        register(sub)
    return parser


def part_commands() -> list:
    """The ``register`` functions of the entry points in :data:`COMMANDS` (:data:`ORDER`
    first, the others by name); one whose module is not importable (a part not installed)
    is skipped (:func:`icidr.plugins.load`)."""
    found = sorted(plugins.load(COMMANDS),
                   key=lambda p: (ORDER.index(p[0]) if p[0] in ORDER else len(ORDER), p[0]))
    return [register for _, register in found]


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    argv = [a for a in argv if a != "--debug"]
    errors.DEBUG = debug or os.environ.get("ICIDR_DEBUG", "") not in ("", "0")
    # the command line writes figures to files: a non-interactive backend, chosen here and
    # never inside a library function (a notebook keeps its own); MPLBACKEND still wins
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser()
    args = parser.parse_args(argv)
    old = {}
    try:  # a batch system's SIGTERM or a closed terminal: stop like Ctrl-C
        for s in (signal.SIGTERM, signal.SIGHUP):
            old[s] = signal.signal(s, _terminate_as_interrupt)
    except ValueError:  # not the main thread (called from a library user's thread)
        pass
    prog = f"icidr {args.command}"
    try:  # every variable the suite reads, like a case key, before anything is touched
        environment.check()
    except CaseError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return errors.BAD_INPUT
    try:
        with warnings.catch_warnings(), locks.scope():  # the command's locks end with it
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


def _debug_traceback() -> None:
    if errors.DEBUG:
        traceback.print_exc()


if __name__ == "__main__":
    sys.exit(main())
