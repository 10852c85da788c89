"""Studies over several runs: variants of a case, their summaries, and
running them in parallel processes (or on a Dask cluster).

A variant is a case with one field changed (``--vary FIELD=v1,v2,...``,
the same dotted paths and units as ``--set``). Every variant is validated
before any run starts. Runs go to separate processes: scikit-sundae holds
the GIL for a whole solve, and results are bit-identical to serial runs.
"""

from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .casefile import CaseError, load_case
from .errors import SolverError
from .solution import Solution


@dataclass
class Variant:
    """One run of a study: its label, case file, overrides and case."""

    label: str
    path: Path
    overrides: list[str]
    case: object


def parse_vary(text: str, source: str) -> tuple[str, list[str]]:
    """``FIELD=v1,v2,...`` -> (FIELD, [v1, v2, ...])."""
    field, sep, values = text.partition("=")
    items = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not field.strip() or not items:
        raise CaseError([f"{source}: --vary {text}: expected FIELD=v1,v2,..."])
    return field.strip(), items


def variants(paths: list[Path], vary: str | None, overrides: list[str]) -> list[Variant]:
    """All variants, validated: one per case file, or one per value of
    ``vary`` for a single case file. Raises CaseError before any run."""
    if vary is None:
        found = [Variant(p.stem, p, list(overrides), load_case(p, overrides)) for p in paths]
        if len({item.case.physical for item in found}) > 1:
            raise CaseError([f"{paths[0]}: a study compares physical cases or dimensionless "
                             "ones, not both"])
        return _unique_labels(found)
    if len(paths) != 1:
        raise CaseError([f"{paths[0]}: --vary takes a single case file"])
    field, values = parse_vary(vary, str(paths[0]))
    found, problems = [], []
    for value in values:
        extra = [*overrides, f"{field}={value}"]
        try:
            found.append(Variant(f"{field}={value}", paths[0], extra, load_case(paths[0], extra)))
        except CaseError as exc:
            problems += exc.problems
    if problems:
        raise CaseError(sorted(set(problems), key=problems.index))
    return _unique_labels(found)


def file_stem(label: str) -> str:
    """The file name (without suffix) of the run ``label``."""
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in label)


def _unique_labels(found: list[Variant]) -> list[Variant]:
    """Number labels whose files would clash (two files named case.yaml in
    different folders, a value given twice): each run gets its own file."""
    used = set()
    for item in found:
        base, n = item.label, 1
        while file_stem(item.label) in used:
            n += 1
            item.label = f"{base}-{n}"
        used.add(file_stem(item.label))
    return found


def relaxation_half_time(sol: Solution, port_area: float) -> float:
    """Time from the end of the first injection until the cavity area has
    fallen half way back to the port area (NaN if it never does)."""
    t, area = sol["time"], sol["cavity area"]
    names = sol.phase_names
    for k in range(len(names) - 1):
        inject, relax = sol.phase == k, sol.phase == k + 1
        if not (inject.any() and relax.any()):
            continue
        start = np.flatnonzero(relax)[0]
        a_end = area[start]
        if a_end <= area[np.flatnonzero(inject)[0]]:
            continue  # not an injection followed by relaxation
        level = port_area + (a_end - port_area) / 2
        below = np.flatnonzero(relax & (area <= level))
        if below.size == 0:
            return float("nan")
        i = below[0]
        return float(np.interp(level, [area[i], area[i - 1]], [t[i], t[i - 1]]) - t[start])
    return float("nan")


def summary(sol: Solution, port_area: float) -> dict:
    """Largest area, relaxation half-time and final area of a run."""
    area = sol["cavity area"]
    return {"largest_area": float(area.max()), "half_time": relaxation_half_time(sol, port_area),
            "final_area": float(area[-1])}


def _solve(path: Path, overrides: list[str]):
    """One run in a worker process: (solution, None) or (partial, message)."""
    import porolines

    try:
        return porolines.solve(load_case(path, overrides)), None
    except SolverError as exc:
        return exc.solution, str(exc)


def run_all(items: list[Variant], workers: int = 1, scheduler: str | None = None,
            progress=None) -> list[tuple[Solution, str | None]]:
    """Solve every variant, in order; ``progress(done, total)`` after each.

    ``workers`` > 1 uses a local process pool; ``scheduler`` a Dask
    distributed cluster at that address."""
    jobs = [(v.path, v.overrides) for v in items]
    results = [None] * len(jobs)
    if scheduler is not None:
        from dask.distributed import Client, as_completed as dask_completed

        with Client(scheduler) as client:
            futures = {client.submit(_solve, *job, pure=False): k for k, job in enumerate(jobs)}
            for done, future in enumerate(dask_completed(futures), 1):
                results[futures[future]] = future.result()
                if progress:
                    progress(done, len(jobs))
        return results
    if workers <= 1:
        for k, job in enumerate(jobs):
            results[k] = _solve(*job)
            if progress:
                progress(k + 1, len(jobs))
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_solve, *job): k for k, job in enumerate(jobs)}
        for done, future in enumerate(as_completed(futures), 1):
            results[futures[future]] = future.result()
            if progress:
                progress(done, len(jobs))
    return results


class Mapper:
    """A ``map`` over jobs for :func:`porolines.fit.fit`: a Dask cluster at
    ``scheduler``, else a local process pool of ``workers`` (serial if 1).
    Use as a context manager."""

    def __init__(self, workers: int = 1, scheduler: str | None = None):
        self.workers, self.scheduler = workers, scheduler
        self._pool = self._client = None

    def __enter__(self):
        if self.scheduler is not None:
            from dask.distributed import Client

            self._client = Client(self.scheduler)
        elif self.workers > 1:
            self._pool = ProcessPoolExecutor(max_workers=self.workers)
        return self

    def __exit__(self, *exc):
        if self._client is not None:
            self._client.close()
        if self._pool is not None:
            self._pool.shutdown()

    def __call__(self, jobs):
        from .fit import _model_job

        if self._client is not None:
            return self._client.gather(self._client.map(_model_job, jobs, pure=False))
        if self._pool is not None:
            return list(self._pool.map(_model_job, jobs))
        return [_model_job(job) for job in jobs]
