"""Run study cells on Dask (a local cluster sized to the machine, or `--scheduler ADDRESS`) or
in-process (`local`), with visible progress (cells done / total, estimated time left)."""
from __future__ import annotations

import os
import sys
import time

from hums_mmae.study.cells import CellSpec, build_models, cached_result, run_cell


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
                spec.rotor_overrides)
        if bank not in seen:
            seen.add(bank)
            out.append(spec)
    return out


def run_cells(specs: list[CellSpec], scheduler: str | None = None) -> list[dict]:
    """Results in the order of `specs`. scheduler: None = local Dask cluster, 'local' = no Dask,
    otherwise the address of an existing Dask scheduler."""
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
        return results
    models = _model_specs([specs[i] for i in todo])
    if scheduler == 'local':
        progress = Progress(len(models), 'filter banks built')
        for spec in models:
            build_models(spec.as_dict())
            progress.step()
        progress = Progress(len(todo), 'cells')
        for i in todo:
            results[i] = run_cell(specs[i].as_dict())
            progress.step()
        return results
    from distributed import Client, LocalCluster, as_completed
    cluster = None
    if scheduler is None:
        os.environ.setdefault('NUMBA_NUM_THREADS', '1')     # one core per worker process
        cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None,
                               scheduler_kwargs={'dashboard': False})   # loopback only, no HTTP
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        progress = Progress(len(models), 'filter banks built')
        for _ in as_completed(client.map(build_models, [s.as_dict() for s in models], pure=False)):
            progress.step()
        futures = client.map(run_cell, [specs[i].as_dict() for i in todo], pure=False)
        index = {f.key: i for f, i in zip(futures, todo)}
        progress = Progress(len(todo), 'cells')
        for future in as_completed(futures):
            results[index[future.key]] = future.result()
            progress.step()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results
