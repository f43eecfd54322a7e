"""hums_runtime.allocator: with the environment a Dask nanny gives its workers
(MALLOC_TRIM_THRESHOLD_=65536) every 1 MiB numpy temporary is mapped afresh, each of its pages a
fault; after keep_freed_memory the same loop reuses freed memory. Page faults, never time."""

import subprocess
import sys

import pytest

CHILD = r"""
import resource
import numpy as np
from hums_runtime.allocator import keep_freed_memory

def faults_of_temporaries(repeats=100):
    a = np.ones(2 ** 17)                      # 1 MiB: above glibc's initial mmap threshold
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeats):
        b = a * 2.0 + 1.0                     # two 1 MiB temporaries a pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

before = faults_of_temporaries()
applied, again = keep_freed_memory(), keep_freed_memory()
faults_of_temporaries(1)                      # the heap grows once to hold them
print(before, applied, again, faults_of_temporaries())
"""


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='glibc mallopt')
def test_freed_memory_is_kept_after_the_nannys_trim_threshold():
    out = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True, check=True,
                         env={'MALLOC_TRIM_THRESHOLD_': '65536', 'PATH': '/usr/bin:/bin',
                              'OPENBLAS_NUM_THREADS': '1'})
    before, applied, again, after = out.stdout.split()
    assert applied == again == 'True'      # set once; the second call only says so
    # a 1 MiB array is 256 pages: mapped anew, at least one fault a page a pass
    assert int(before) >= 100 * 256
    # then the heap's freed blocks serve them: a few arrays' growth at most (measured 256), not
    # a fault a page a pass
    assert int(after) < 5 * 256
