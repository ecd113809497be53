"""LAMMPS never outlives its driver: ``python .../dem/guard.py DRIVER_PID CMD...``.

The driver (:func:`dem.repeat._run_lammps`) starts this guard in a new session; the guard
runs CMD (LAMMPS, or mpiexec and its ranks) in that same process group, so the driver's
SIGTERM to the group (Ctrl-C, ``stop``) reaches all of them at once, as before. The guard
also checks once a second that DRIVER_PID is still its parent: when the driver has died --
even by SIGKILL or a node's OOM killer, which no handler of the driver sees -- it sends
SIGTERM to the group (mpiexec forwards it to its ranks), and SIGKILL after 10 s. Its exit
code is CMD's (128 + n for a signal n).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

POLL_SECONDS = 1.0
GRACE_SECONDS = 10.0


def _take_down(p: subprocess.Popen) -> None:
    """SIGTERM to this process group (the guard ignores it), SIGKILL after the grace."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    group = os.getpgid(0)
    os.killpg(group, signal.SIGTERM)
    try:
        p.wait(timeout=GRACE_SECONDS)
    except subprocess.TimeoutExpired:
        pass
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.killpg(group, signal.SIGKILL)       # what is left, the guard included


def guard(driver: int, cmd: list[str]) -> int:
    p = subprocess.Popen(cmd)
    while True:
        try:
            rc = p.wait(timeout=POLL_SECONDS)
            return rc if rc >= 0 else 128 - rc
        except subprocess.TimeoutExpired:
            if os.getppid() != driver:
                _take_down(p)
                return 128 + signal.SIGTERM


def command(cmd: list[str]) -> list[str]:
    """``cmd`` wrapped in the guard, watching this process (run as a script: the stdlib only,
    not the ``dem`` package's imports)."""
    return [sys.executable, os.path.abspath(__file__), str(os.getpid()), *cmd]


if __name__ == "__main__":
    sys.exit(guard(int(sys.argv[1]), sys.argv[2:]))
