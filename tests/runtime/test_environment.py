"""hums_runtime.environment: share files through the ament index (the source tree as the
fallback), outputs in $HUMS_DATA_DIR or ./bags (never next to the code), the loopback Fast DDS
profile from the package share, loudly absent. hums_runtime only: `colcon test` runs this tier
for hums_runtime with nothing else of ours on the path."""

import os
from pathlib import Path

import pytest

from hums_runtime import environment


def test_outputs_default_to_bags_in_the_current_directory(tmp_path, monkeypatch):
    monkeypatch.delenv("HUMS_DATA_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    assert environment.data_dir() == tmp_path / "bags"
    monkeypatch.setenv("HUMS_DATA_DIR", "")  # empty = unset
    assert environment.data_dir() == tmp_path / "bags"


def test_outputs_go_to_hums_data_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("HUMS_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.chdir("/")
    assert environment.data_dir() == tmp_path / "data"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HUMS_DATA_DIR", "rel")  # relative: to the current directory
    assert environment.data_dir() == tmp_path / "rel"


def test_share_found_in_the_first_ament_prefix_that_has_it(tmp_path, monkeypatch):
    for prefix in ("a", "b"):
        (tmp_path / prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (tmp_path / "b" / "share" / "ament_index" / "resource_index" / "packages" / "hums_runtime").touch()
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'a'}:{tmp_path / 'b'}")
    assert environment.package_share("hums_runtime") == tmp_path / "b" / "share" / "hums_runtime"


def test_share_falls_back_to_the_source_tree_or_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))  # an empty prefix
    source = environment.source_package_dir("hums_runtime")
    if source is None:  # running from an install tree (plain colcon build): no source fallback
        with pytest.raises(FileNotFoundError, match=r"'hums_runtime' is neither in the ament index"):
            environment.package_share("hums_runtime")
    else:
        assert (source / "package.xml").read_text().count("<name>hums_runtime</name>") == 1
        assert environment.package_share("hums_runtime") == source
    with pytest.raises(FileNotFoundError, match=str(tmp_path)):
        environment.package_share("no_such_package")


def test_a_missing_fastdds_profile_is_one_warning_not_silence(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(environment, "fastdds_profile_path", lambda env=None: tmp_path / "gone.xml")
    monkeypatch.setattr(environment, "_warned_no_profile", False)
    envs = [environment.localhost_env(base={}) for _ in range(3)]
    assert all("FASTRTPS_DEFAULT_PROFILES_FILE" not in e for e in envs)
    assert all(e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" for e in envs)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "loopback Fast DDS profile not found" in lines[0], lines
    assert str(tmp_path / "gone.xml") in lines[0]
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in environment.localhost_env(
        base={"HUMS_FASTDDS_PROFILE": "0"})


def test_a_child_gets_the_profile_of_its_own_ament_prefixes(tmp_path):
    share = tmp_path / "share"
    (share / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (share / "ament_index" / "resource_index" / "packages" / "hums_runtime").touch()
    (share / "hums_runtime" / "config").mkdir(parents=True)
    (share / "hums_runtime" / "config" / "fastdds_localhost.xml").write_text("<profiles/>")
    env = environment.localhost_env(base={"AMENT_PREFIX_PATH": str(tmp_path)})
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(share / "hums_runtime" / "config" /
                                                        "fastdds_localhost.xml")


def test_the_profile_comes_from_the_package_share():
    # this process's environment (a sourced overlay's AMENT_PREFIX_PATH), without the profile
    # that conftest's ensure_ros_env already put into it
    base = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    profile = Path(environment.localhost_env(base=base)["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert profile == environment.package_share("hums_runtime") / "config" / "fastdds_localhost.xml"
    assert "127.0.0.1" in profile.read_text()
