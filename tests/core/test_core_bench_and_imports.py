"""bench_core returns sane numbers; the core imports no ROS."""

import ast
import pathlib

import hums_mmae
from hums_mmae.bench_core import bench_core

CORE = ("model", "bank", "riccati", "decisions", "montecarlo", "experiment", "bench_core", "errors")


def test_bench_core_smoke(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, n=2, m=2, name=f"m{j}") for j in range(2)]
    z = simulate(models[0], 3, 8, rng)
    out = bench_core(models, z, repeats=1, filterpy_runs=1)
    single = out["single_run"]
    assert single["max_abs_prob_diff_vs_filterpy"] < 1e-9
    for key in ("mmae_periodic_us_per_sample_min", "filterpy_us_per_sample_min", "filterpy_over_mmae_periodic"):
        assert single[key] > 0
    assert out["monte_carlo"]["runs"] == 3 and out["monte_carlo"]["filterpy_over_mmae"] > 0
    memory = out["memory"]
    assert memory["mmae_batched_with_residuals_peak_bytes"] > memory["mmae_batched_peak_bytes"] > 0


def test_core_modules_import_no_rclpy():
    package = pathlib.Path(hums_mmae.__file__).parent
    for name in CORE:
        tree = ast.parse((package / f"{name}.py").read_text())
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
        assert not imported & {"rclpy", "rosbags", "mcap"}, (name, imported)
