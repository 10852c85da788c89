"""Running independent jobs in this process, in a local process pool, or on
a Dask distributed cluster: the one executor that studies and fits share.

scikit-sundae holds the GIL for a whole solve, so parallel solves need
processes, not threads; results come back in the order of the jobs and are
bit-identical to serial runs.
"""

from concurrent.futures import ProcessPoolExecutor, as_completed

from .errors import PorolinesError


class Executor:
    """``map(function, jobs)`` over one of three back ends: a Dask cluster
    at ``scheduler``, else a pool of ``workers`` local processes, else (one
    worker) this process. ``function`` must be a module-level function (it
    is pickled). Use as a context manager."""

    def __init__(self, workers: int = 1, scheduler: str | None = None):
        self.workers, self.scheduler = workers, scheduler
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

    def __exit__(self, *exc):
        if self._client is not None:
            self._client.close()
        if self._pool is not None:
            self._pool.shutdown()

    def map(self, function, jobs: list, progress=None) -> list:
        """``[function(job) for job in jobs]``, computed on the back end;
        ``progress(done, total)`` after each job finishes."""
        results = [None] * len(jobs)
        if self._client is not None:
            from dask.distributed import as_completed as finished

            futures = {self._client.submit(function, job, pure=False): k
                       for k, job in enumerate(jobs)}
        elif self._pool is not None:
            futures = {self._pool.submit(function, job): k for k, job in enumerate(jobs)}
            finished = as_completed
        else:
            for k, job in enumerate(jobs):
                results[k] = function(job)
                if progress:
                    progress(k + 1, len(jobs))
            return results
        for done, future in enumerate(finished(futures), 1):
            results[futures[future]] = future.result()
            if progress:
                progress(done, len(jobs))
        return results
