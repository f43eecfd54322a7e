"""`hums bench --node`'s parts (issue 28.15, docs/mmae.md "The MMAE node's cost"): the flight
variants it can fly side by side, and the split of a node's CPU into its own process and its
descendants (the MMAE node's severity worker)."""

import json
import os
import subprocess
import sys

import pytest

from hums_mmae.bench.node import flight_variants
from hums_mmae.core.errors import ParameterError
from hums_mmae.tools.launcher import cpu_own_s, cpu_tree_s

BURN_S = 0.3   # the child's own CPU before it reports


def test_flight_variants_the_defaults_first_and_only_those_asked_for():
    every = flight_variants()
    assert next(iter(every)) == "defaults" and every["defaults"] == {}
    assert every["severity_estimates_none"] == {"severity_estimates": "none"}
    some = flight_variants(("severity_estimates_none", "per_sample_wakeup"))
    assert list(some) == ["defaults", "severity_estimates_none", "per_sample_wakeup"]
    assert some["per_sample_wakeup"] == every["per_sample_wakeup"]
    with pytest.raises(ParameterError, match="bogus"):
        flight_variants(("bogus",))


def test_a_process_trees_cpu_counts_its_child_and_its_own_does_not():
    child = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\n"
         f"while time.process_time() < {BURN_S}: pass\n"
         "print('burnt', flush=True)\nsys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "burnt"
        own, tree = cpu_own_s(os.getpid()), cpu_tree_s(os.getpid())
        child_s = cpu_own_s(child.pid)
        assert child_s >= BURN_S - 0.02          # clock ticks of 10 ms
        assert tree - own == pytest.approx(child_s, abs=0.05)
    finally:
        child.stdin.close()
        child.wait(10)
    assert cpu_own_s(child.pid) is None          # gone: nothing to count


BLAS_PROBE = """
import json, os, sys, types
from hums_runtime.environment import BLAS_THREAD_VARS
for v in BLAS_THREAD_VARS:
    os.environ.pop(v, None)
if sys.argv[2]:
    os.environ["OPENBLAS_NUM_THREADS"] = sys.argv[2]
import hums_mmae.cli as cli
seen = {}
class Commands(types.ModuleType):
    def __getattr__(self, name):   # instead of the command: what it would start with
        def record(args):
            seen.update(command=name, env={v: os.environ.get(v) for v in BLAS_THREAD_VARS},
                        numpy_before="numpy" in sys.modules)
            return 0
        return record
sys.modules["hums_mmae.commands"] = Commands("hums_mmae.commands")
assert "numpy" not in sys.modules
cli.main(json.loads(sys.argv[1]))
print(seen)
"""


@pytest.mark.parametrize("argv", [["bench", "--node", "--flights", "0"],
                                  ["study", "disturbance", "--scheduler", "local"]],
                         ids=["bench_node", "study_in_process"])
@pytest.mark.parametrize("given", [None, "2"], ids=["unset", "set_by_the_user"])
def test_every_command_runs_one_blas_thread_unless_the_user_sets_it(argv, given):
    """`hums bench --node` times the node's layers as the flown node runs them, and an
    in-process study runs its cells as Dask's workers do: with one BLAS thread, set before
    numpy's import (cli.main)."""
    out = subprocess.run([sys.executable, "-c", BLAS_PROBE, json.dumps(argv), given or ""],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    seen = eval(out.strip().splitlines()[-1])  # noqa: S307 - the probe's own dict
    assert seen["command"].startswith("cmd_")    # the command was reached
    assert seen["numpy_before"] is False    # set before numpy's import, so it takes effect
    assert seen["env"]["OPENBLAS_NUM_THREADS"] == (given or "1")
    assert seen["env"]["OMP_NUM_THREADS"] == "1" and seen["env"]["MKL_NUM_THREADS"] == "1"
