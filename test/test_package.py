"""ROS 2 package layout: colcon build installs the executables under lib/microwalk_ros."""

import shutil
import subprocess
import sys

import pytest
from conftest import REPO

EXECUTABLES = ("microwalk", "simulator", "driver", "recorder", "player", "bringup")


def test_model_core_imports_no_ros():
    code = (
        "import sys; import microwalk_ros.core.simulation, microwalk_ros.core.summary, microwalk_ros.studies.sweep; "
        "bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl', 'std_msgs'))]; print(bad); assert not bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon not installed")
def test_colcon_build_installs_executables(tmp_path):
    ws = tmp_path / "ws"
    src = ws / "src" / "microwalk_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "*.egg-info"))
    r = subprocess.run(["colcon", "build", "--base-paths", "src"], cwd=ws, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    lib = ws / "install" / "microwalk_ros" / "lib" / "microwalk_ros"
    for exe in EXECUTABLES:
        assert (lib / exe).exists(), exe
    share = ws / "install" / "microwalk_ros" / "share" / "microwalk_ros"
    assert (share / "package.xml").exists()
    assert (share / "config" / "robots" / "proto_80mm.yaml").exists()
    assert (
        ws / "install" / "microwalk_ros" / "share" / "ament_index" / "resource_index" / "packages" / "microwalk_ros"
    ).exists()
