"""Running independent jobs in this process, in a local process pool, or on
a Dask distributed cluster: the one executor that studies and fits share.

IDA is called holding the GIL (ctypes' PyDLL: its linear solver,
SuperLU_MT, is not safe in two threads at once; a Python callback lets
the GIL go to another thread only while it runs Python, never inside the
solver), so parallel solves need processes, not threads (the compiled
march alone lets the GIL go); results come back in the order of the jobs
and are bit-identical to serial runs.
"""

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from .errors import PorolinesError


class Executor:
    """``map(function, jobs)`` over one of three back ends: a Dask cluster
    at ``scheduler``, else a pool of ``workers`` local processes, else (one
    worker) this process. ``function`` must be a module-level function (it
    is pickled). Use as a context manager. ``stopped()``: whether an
    interrupt was asked for that Python did not raise where we wait (it
    lost the KeyboardInterrupt in a weakref callback): checked after each
    job, and while waiting for the pool, then raised here."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, stopped=lambda: False):
        self.workers, self.scheduler, self.stopped = workers, scheduler, stopped
        self._pool = self._client = None

    def __enter__(self):
        if self.scheduler is not None:
            try:
                from dask.distributed import Client
            except ImportError:
                raise PorolinesError(f"--scheduler {self.scheduler}: dask.distributed is not "
                                     "installed (pip install 'dask[distributed]'), or give "
                                     "--workers N for local processes") from None
            try:
                self._client = Client(self.scheduler)
            except OSError as exc:  # no scheduler there: dask waits 30 s, then says so
                raise PorolinesError(f"--scheduler {self.scheduler}: {exc}") from None
        elif self.workers > 1:
            self._pool = ProcessPoolExecutor(max_workers=self.workers)
        return self

    def __exit__(self, kind, exc, traceback):
        if self._client is not None:
            self._client.close()
        if self._pool is not None:
            if kind is not None:  # an interrupt or a failure: no job is waited for
                for process in list(self._pool._processes.values()):  # noqa: SLF001
                    process.kill()  # a worker only computes: nothing of it is lost
            self._pool.shutdown(cancel_futures=True)

    def map(self, function, jobs: list, progress=None, each=None) -> list:
        """``[function(job) for job in jobs]``, computed on the back end;
        ``each(k, result)`` with the result of job k as soon as it is done,
        then ``progress(done, total)``."""
        results = [None] * len(jobs)
        if self._client is not None:
            from dask.distributed import as_completed as finished

            futures = {self._client.submit(function, job, pure=False): k
                       for k, job in enumerate(jobs)}
        elif self._pool is not None:
            futures = {self._pool.submit(function, job): k for k, job in enumerate(jobs)}
            finished = self._finished
        else:
            for k, job in enumerate(jobs):
                results[k] = function(job)
                self._done(k, results[k], k + 1, len(jobs), each, progress)
            return results
        for done, future in enumerate(finished(futures), 1):
            k = futures[future]
            results[k] = future.result()
            self._done(k, results[k], done, len(jobs), each, progress)
        return results

    def _done(self, k, result, done, total, each, progress):
        if each:
            each(k, result)
        if progress:
            progress(done, total)
        if self.stopped():
            raise KeyboardInterrupt

    def _finished(self, futures):
        """The pool's futures as they finish, ``stopped()`` checked meanwhile."""
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            yield from done
            if self.stopped():
                raise KeyboardInterrupt
