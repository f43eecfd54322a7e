"""Run study cells on Dask (a local cluster sized to the machine, or `--scheduler ADDRESS`) or
in-process (`local`), with visible progress (cells done / total, estimated time left)."""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable

from hums_mmae.study.cells import CellSpec, build_models, cached_result, run_cell, run_cell_group, use_shared_gain_cache
from hums_runtime.allocator import keep_freed_memory

# One core per worker process: numba's threads in the workers only. Set through the nannies,
# never in this process's os.environ: numba re-reads NUMBA_NUM_THREADS whenever it compiles or
# loads a kernel, and refuses a value other than the one its threads were launched with (the
# report's elastic kernels, after the cluster, failed so).
WORKER_ENV = {'NUMBA_NUM_THREADS': '1'}


class Progress:
    def __init__(self, total: int, label: str, stream=sys.stderr):
        self.total, self.label, self.stream = total, label, stream
        self.done, self.start = 0, time.perf_counter()

    def step(self, n: int = 1) -> None:
        self.done += n
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done) if self.done else float('nan')
        print(f'[study] {self.label} {self.done}/{self.total}, {elapsed:.0f} s elapsed, '
              f'about {eta:.0f} s left', file=self.stream, flush=True)


def _model_specs(specs):
    """One spec per distinct bank (the models every cell of that bank needs)."""
    seen, out = set(), []
    for spec in specs:
        bank = (spec.blade, spec.sensors, spec.level, spec.severities, spec.samples_per_rev,
                spec.rotor_overrides, spec.bank)
        if bank not in seen:
            seen.add(bank)
            out.append(spec)
    return out


def _truth_groups(specs, todo):
    """The cells to run, grouped by their truth runs (CellSpec.truth_group): one task per group
    integrates each batch once for all of its cells. The longest tasks first (an elastic cell,
    about 6 s on one core, then the groups with the most cells), so no worker is left with a
    long task at the end while the other idles."""
    groups: dict = {}
    for i in todo:
        groups.setdefault(specs[i].truth_group, []).append(i)
    return sorted(groups.values(), key=lambda g: (specs[g[0]].blade == 'elastic', len(g)),
                  reverse=True)


@dataclasses.dataclass(frozen=True)
class SideTask:
    """Work of the study beside its cells (a report's time histories, model-mismatch pictures,
    the detectability map): ``fn(*args)``, independent of the cells' results. On a cluster it
    runs among the cells (``first``: before them, for a long one, so it does not finish last
    on one worker while the other idles; else after them, filling the tail); in-process after
    the cells."""
    fn: Callable
    args: tuple = ()
    first: bool = False


def run_side_task(task: SideTask):
    """A side task where it runs (a Dask worker or this process): with the banks' shared
    Riccati cache, as the cells have it."""
    use_shared_gain_cache()
    return task.fn(*task.args)


def run_cells(specs: list[CellSpec], scheduler: str | None = None) -> list[dict]:
    """Results in the order of `specs`. scheduler: None = local Dask cluster, 'local' = no Dask,
    otherwise the address of an existing Dask scheduler. A task is a truth group's cells."""
    return run_cells_and(specs, scheduler)[0]


def run_cells_and(specs: list[CellSpec], scheduler: str | None = None,
                  side: dict[str, SideTask] | None = None) -> tuple[list[dict], dict]:
    """``run_cells`` and, on the same workers, the side tasks: (cell results, name -> side
    task's result)."""
    side = dict(side or {})
    if scheduler == 'local':
        keep_freed_memory()     # this process runs the cells: as the workers below
    todo = [i for i, s in enumerate(specs) if cached_result(s) is None]
    results = [None] * len(specs)
    for i, spec in enumerate(specs):
        if i not in todo:
            results[i] = run_cell(spec.as_dict())
    if todo:
        print(f'[study] {len(specs) - len(todo)} of {len(specs)} cells cached; running {len(todo)}',
              file=sys.stderr, flush=True)
    else:
        print(f'[study] all {len(specs)} cells cached', file=sys.stderr, flush=True)
    if not todo and (not side or scheduler == 'local'):
        return results, {name: run_side_task(task) for name, task in side.items()}
    models = _model_specs([specs[i] for i in todo])
    groups = _truth_groups(specs, todo)
    if scheduler == 'local':
        progress = Progress(len(models), 'filter banks built')
        for spec in models:
            build_models(spec.as_dict())
            progress.step()
        progress = Progress(len(todo), 'cells')
        for group in groups:
            for i, result in zip(group, run_cell_group([specs[i].as_dict() for i in group])):
                results[i] = result
            progress.step(len(group))
        return results, {name: run_side_task(task) for name, task in side.items()}
    from distributed import Client, LocalCluster, as_completed
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None,
                               scheduler_kwargs={'dashboard': False},   # loopback only, no HTTP
                               env=WORKER_ENV)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        # every worker, now and any that joins later, keeps its freed memory for the next numpy
        # temporaries (hums_runtime.allocator): Dask's nanny starts them with
        # MALLOC_TRIM_THRESHOLD_=65536, with which glibc maps, faults and unmaps every array
        # above 128 KiB (case 10's workers: a quarter of their CPU in the kernel)
        client.register_worker_callbacks(keep_freed_memory)
        # Dask runs the ready task of the highest priority first: the long side tasks, then
        # the bank builds and the cells in their order (longest first), then the short side
        # tasks, which fill the workers' tail
        side_futures = {name: client.submit(run_side_task, task, pure=False,
                                            priority=10 if task.first else -10)
                        for name, task in side.items()}
        progress = Progress(len(models), 'filter banks built')
        for _ in as_completed(client.map(build_models, [s.as_dict() for s in models], pure=False)):
            progress.step()
        futures = client.map(run_cell_group, [[specs[i].as_dict() for i in g] for g in groups],
                             pure=False)
        index = {f.key: g for f, g in zip(futures, groups)}
        progress = Progress(len(todo), 'cells')
        for future in as_completed(futures):
            group = index[future.key]
            for i, result in zip(group, future.result()):
                results[i] = result
            progress.step(len(group))
        side_results = {name: future.result() for name, future in side_futures.items()}
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results, side_results
