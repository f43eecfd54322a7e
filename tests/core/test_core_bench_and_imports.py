"""bench_core returns sane numbers; the core imports no ROS."""

import ast
import pathlib

import hums_mmae
from hums_mmae.bench.core import bench_core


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


ROS = {"rclpy", "rosbags", "mcap", "mcap_ros2", "rosidl_runtime_py", "std_msgs", "sensor_msgs",
       "geometry_msgs", "diagnostic_msgs", "hums_interfaces", "hums_runtime"}
# the ROS adapters of the model packages (the truth node, its parameters, its simulation
# worker, the message conversion): everything else there is the method and the models
ADAPTERS = {"hums_truth/truth_node.py", "hums_truth/truth_params.py", "hums_truth/run_source.py",
            "hums_sensors/messages.py"}


def _method_modules():
    """hums_mmae/core and every module of the rotor and sensor model packages."""
    import hums_sensors
    import hums_truth

    core = pathlib.Path(hums_mmae.__file__).parent / "core"
    files = sorted(core.rglob("*.py"))
    for pkg in (hums_truth, hums_sensors):
        root = pathlib.Path(pkg.__file__).parent
        files += [f for f in sorted(root.rglob("*.py"))
                  if f"{root.name}/{f.relative_to(root).as_posix()}" not in ADAPTERS]
    return files


def _imports(path):
    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            imported.add(node.module.split(".")[0])
    return imported


def test_core_and_model_modules_import_no_ros():
    files = _method_modules()
    assert len(files) > 30 and any(f.name == "bank.py" for f in files)
    offenders = {str(f): sorted(_imports(f) & ROS) for f in files if _imports(f) & ROS}
    assert not offenders, offenders


def test_the_walk_catches_an_rclpy_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from rclpy.node import Node\n    return Node\n")
    assert _imports(bad) & ROS == {"rclpy"}


def test_importing_the_core_loads_no_rclpy():
    import subprocess
    import sys

    mods = sorted({".".join(f.with_suffix("").parts[-3:]) for f in
                   (pathlib.Path(hums_mmae.__file__).parent / "core").glob("*.py")
                   if f.name != "__init__.py"})
    code = ("import sys; " + "; ".join(f"import {m}" for m in mods)
            + "; import hums_truth.rigid.truth, hums_truth.elastic.truth, hums_sensors.sensors"
            + "; bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'hums_runtime')]"
            + "; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_cli_fault_choices_are_the_rotor_faults():
    from hums_mmae import cli
    from hums_truth.rigid.faults import FAULT_NAMES

    assert cli.FAULT_CHOICES == ("none", *FAULT_NAMES)


def test_cli_parser_imports_nothing_heavy():
    """`hums --help` builds every subcommand's parser without numpy, rclpy or matplotlib (that
    keeps it fast; the time itself is not a unit test). Of hums_truth it reads only the run
    length's limits (hums_truth.acquisition, a module that imports nothing)."""
    import subprocess
    import sys

    code = ("import sys; from hums_mmae import cli; p = cli.build_parser(); "
            "p.parse_args(['fly', '--fault', 'moisture']); p.parse_args(['study', 'cell']); "
            "heavy = sorted({m.split('.')[0] for m in sys.modules} & "
            "{'numpy', 'scipy', 'rclpy', 'matplotlib', 'numba'}); "
            "truth = sorted(m for m in sys.modules if m.startswith('hums_truth')); "
            "assert not heavy, heavy; "
            "assert set(truth) <= {'hums_truth', 'hums_truth.acquisition'}, truth")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
