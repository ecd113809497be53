"""Exit codes of every ``icidr`` command and the errors that map to them.

* 0: done (for ``validate``: DEM and iCIDR agree);
* 1: done, and DEM and iCIDR disagree (a result, not a failure);
* 2: bad case, option or input path (:class:`icidr.case.CaseError`, bad arguments);
* 3: a run or a section failed (:class:`RunFailed`): a DEM repeat failed or its files are
  damaged, no repeat finished, a section of ``icidr paper`` failed, an unexpected error;
* 130: interrupted (Ctrl-C, SIGTERM, SIGHUP): runs are marked interrupted; rerun the same
  command to resume.

Every error a user can cause is printed as one line naming the file, key or option;
``icidr --debug ...`` (or ``--debug`` anywhere on the line) adds the traceback.
"""

from __future__ import annotations

import contextlib

OK = 0
DISAGREES = 1
BAD_INPUT = 2
FAILED = 3
INTERRUPTED = 130

INTERRUPTED_MESSAGE = "interrupted; rerun the same command to resume"

DEBUG = False  # set by ``icidr --debug``; code that reports and goes on prints tracebacks


class RunFailed(RuntimeError):
    """A run could not produce its result (exit code 3): the message says which and why."""


@contextlib.contextmanager
def run_failures():
    """A RuntimeError of a run (no repeat finished, too few steady points, ...) becomes
    :class:`RunFailed`: one line and exit code 3."""
    try:
        yield
    except RunFailed:
        raise
    except RuntimeError as e:
        raise RunFailed(str(e)) from e


def os_error_line(e: OSError) -> str:
    """One line for a file-system error: what failed, on which path."""
    what = e.strerror or e.__class__.__name__
    if e.filename is not None:
        return f"{e.filename}: {what}"
    return str(e) or what
