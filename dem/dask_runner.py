"""DEM repeats as Dask tasks: each repeat is one task that runs its own LAMMPS process.

``run_on_dask(address, case, out_dir, indices, ...)`` connects to the scheduler at
``address`` (``"local"``: a ``LocalCluster`` of ``workers`` single-threaded worker
processes, closed afterwards) and submits :func:`dem.repeat.run_repeat` for every repeat.
The task runs on a worker exactly what a local run does, in ``out_dir/repeat_NNN``, which
must therefore be on a file system the workers share with the client (on HPC: the cluster's
shared file system). The case travels as its validated values; the LAMMPS launcher is
resolved on the worker (``ICIDR_LMP``/``ICIDR_MPIEXEC`` or the worker's own environment).
Connecting gives up after ``ICIDR_DASK_TIMEOUT`` seconds (default 30).

Reuse and failure isolation are those of :func:`run_repeat`: a finished repeat is reused,
a failed one is reported with its LAMMPS error and the others go on; a task lost with its
worker is reported as a failed repeat. Ctrl-C sets a Dask ``Event`` that the running tasks
poll; they stop LAMMPS and mark their repeats interrupted, then KeyboardInterrupt is
re-raised. Dask is the optional extra ``pip install 'icidr[dask]'``.
"""

from __future__ import annotations

import contextlib
import signal
import time
import uuid
from pathlib import Path

from icidr.case import Case, CaseError, validate
from dem.lammps_env import launcher
from dem.repeat import RepeatResult, repeat_dir, run_repeat

_EVENT_POLL = 2.0  # seconds between checks of the stop event by a running task


class _StopFlag:
    """``is_set()`` of a named Dask Event, asked at most every _EVENT_POLL seconds."""

    def __init__(self, name: str):
        self.name, self._last, self._set = name, 0.0, False

    def is_set(self) -> bool:
        now = time.monotonic()
        if not self._set and now - self._last >= _EVENT_POLL:
            from distributed import Event

            self._last = now
            try:
                self._set = Event(self.name).is_set()
            except Exception:  # no answer: stop only if this worker itself is going down
                self._set = _worker_closing()
        return self._set


def _worker_closing() -> bool:
    try:
        from distributed import get_worker

        return get_worker().status.name not in ("running", "paused", "init")
    except Exception:
        return True


def _task(values: dict, source: str, index: int, out_dir: str, stages, ranks, lmp, mpiexec,
          stop_name: str):
    """On a worker: rebuild the case, resolve the launcher, run the repeat."""
    case = Case(validate(values), source)
    stop = _StopFlag(stop_name)
    if stop.is_set():  # queued when Ctrl-C came: do not start
        return RepeatResult(index, case.dem.seed + index, repeat_dir(out_dir, index), False,
                            "interrupted", status="not started")
    return run_repeat(case, index, Path(out_dir), stages=stages, ranks=ranks,
                      lau=launcher(lmp, mpiexec), stop=stop)


@contextlib.contextmanager
def _sigint_ignored():
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _client(address: str, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CaseError(f"--dask {address!r}: Dask is not installed; pip install "
                        "'icidr[dask]' (dask[distributed])") from None
    if address == "local":
        # the workers are children of this process: keep the terminal's Ctrl-C from them
        # (they inherit an ignored SIGINT), so that they stop their LAMMPS through the stop
        # event and mark the repeats interrupted instead of dying mid-task
        with _sigint_ignored():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
        return Client(cluster), cluster
    from icidr.environment import dask_timeout

    timeout = dask_timeout()
    try:
        return Client(address, timeout=timeout), None
    except (OSError, TimeoutError, ValueError) as e:
        raise CaseError(f"--dask {address!r} (or ICIDR_DASK): cannot connect to a Dask "
                        f"scheduler there: {e}") from None


def check_scheduler(address: str) -> None:
    """CaseError (exit 2) unless a Dask scheduler answers at ``address`` (checked before a
    command touches its directory; 'local' needs only Dask installed)."""
    if address == "local":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise CaseError(f"--dask {address!r}: Dask is not installed; pip install "
                            "'icidr[dask]' (dask[distributed])") from None
        return
    client, _ = _client(address, 1)
    client.close()


def run_on_dask(address: str, case, out_dir, indices, *, stages, ranks, lmp, mpiexec,
                workers, procs: dict, steps, on_done):
    """The RepeatResults of ``indices`` run as Dask tasks (see the module)."""
    from distributed import Event, as_completed

    client, cluster = _client(address, workers)
    stage_start, stage_end, stage_list = steps
    stop_name = f"icidr-stop-{uuid.uuid4().hex}"
    stop = Event(stop_name, client=client)
    out = str(Path(out_dir).resolve())
    futures = {}
    try:
        for k in indices:
            f = client.submit(_task, case.to_dict(), case.source, k, out, tuple(stage_list),
                              ranks, lmp, mpiexec, stop_name, key=f"icidr-repeat-{k:03d}-"
                              f"{stop_name[-8:]}", pure=False, retries=0)
            futures[f] = k
            procs[k] = (None, repeat_dir(out_dir, k), stage_start(stage_list[0]),
                        stage_end[stage_list[-1]])
        results = {}
        try:
            for f in as_completed(list(futures)):
                k = futures[f]
                procs.pop(k, None)
                try:
                    r = f.result()
                except CaseError:
                    raise
                except Exception as e:  # the worker died, the task was lost: this repeat fails
                    r = RepeatResult(k, case.dem.seed + k, repeat_dir(out_dir, k), False,
                                     f"Dask task failed: {type(e).__name__}: {e}")
                results[k] = r
                on_done(r)
        except BaseException:
            stop.set()  # running tasks stop LAMMPS and mark their repeats interrupted,
            deadline = time.monotonic() + 60  # queued ones return without starting
            for f in futures:
                try:
                    f.result(timeout=max(0.1, deadline - time.monotonic()))
                except Exception:
                    pass
            raise
        return [results[k] for k in indices]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

