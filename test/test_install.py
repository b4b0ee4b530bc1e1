"""A fresh install works the first time: the package alone in a new venv, an empty compile cache.

Slow (a venv, the wheels from pip's cache or the index, the kernels compiled from nothing):
a few minutes. It is the newcomer's first run, which no other test sees.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosproc import fresh_domain, node_env

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)

REPO = Path(__file__).resolve().parents[1]
IGNORED = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "*.egg-info", "__pycache__", ".*cache")


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory):
    """``pip install .[ros]`` of a copy of the source tree into a new venv, nothing else."""
    root = tmp_path_factory.mktemp("fresh")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=IGNORED)
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", f"{src}[ros]"],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert pip.returncode == 0, pip.stderr[-3000:]
    shutil.rmtree(src)  # the installed package must not need its source tree
    return venv


def _env(venv: Path, cache: Path) -> dict:
    env = node_env(fresh_domain())
    for key in ("VIRTUAL_ENV", "AMENT_PREFIX_PATH", "PYTHONPATH"):  # nothing of the development venv
        env.pop(key, None)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    env["NUMBA_CACHE_DIR"] = str(cache)  # empty: the kernels compile from nothing
    return env


def test_the_first_bringup_on_a_fresh_install_records_a_full_bag(fresh_venv, tmp_path, figure):
    cache = fresh_venv.parent / "numba-cache"
    cache.mkdir()
    bag = tmp_path / "first"
    r = subprocess.run(
        [str(fresh_venv / "bin" / "bringup"), "--duration", "3", "--out", str(bag)],
        env=_env(fresh_venv, cache),
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    assert "kernels ready in" in r.stderr
    n = int(r.stdout.split("(")[-1].split()[0])  # "... walked X mm/s (N odometry messages)"
    speed = float(r.stdout.split("walked ")[1].split()[0])
    figure("first bringup: odometry messages in 3 s", n)
    figure("first bringup: walked (mm/s)", speed)
    assert n >= 2500 and speed > 0
    assert any(cache.rglob("*.nbi")), "the compile cache was not written"


def test_the_package_alone_writes_a_bag_from_the_command_line(fresh_venv, tmp_path):
    cache = fresh_venv.parent / "numba-cache"  # (compiled by bringup when the test above ran)
    cache.mkdir(exist_ok=True)
    bag = tmp_path / "sim"
    r = subprocess.run(
        [str(fresh_venv / "bin" / "microwalk"), "simulate", "--duration", "1", "--out", str(bag)],
        env=_env(fresh_venv, cache),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    assert (bag / "metadata.yaml").exists() and "bag written" in r.stdout


@pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon not installed")
def test_a_colcon_install_runs_the_first_time(fresh_venv, tmp_path, figure):
    """The colcon-installed copy (its own source path: numba compiles anew) records a full bag.

    Run with the fresh venv's interpreter and the install on PYTHONPATH, as a sourced
    workspace does; the development venv's editable install would shadow the installed copy.
    """
    ws = tmp_path / "ws"
    shutil.copytree(REPO, ws / "src" / "microwalk_ros", ignore=IGNORED)
    r = subprocess.run(["colcon", "build", "--base-paths", "src"], cwd=ws, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    install = ws / "install" / "microwalk_ros"
    for exe in ("microwalk", "simulator", "driver", "recorder", "player", "bringup"):
        assert (install / "lib" / "microwalk_ros" / exe).exists(), exe
    assert (install / "share" / "microwalk_ros" / "config" / "robots" / "proto_80mm.yaml").exists()
    assert (install / "share" / "ament_index" / "resource_index" / "packages" / "microwalk_ros").exists()
    site = next((install / "lib").glob("python3*/site-packages"))
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = _env(fresh_venv, cache)
    env["PYTHONPATH"] = str(site)
    env["AMENT_PREFIX_PATH"] = f"{ws / 'install' / 'microwalk_ros'}{os.pathsep}{fresh_venv}"
    python = str(fresh_venv / "bin" / "python")
    where = subprocess.run(
        [python, "-c", "import microwalk_ros; print(microwalk_ros.__file__)"],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,  # (not the source tree, which python -c would import from)
    )
    assert where.stdout.startswith(str(site)), where.stdout + where.stderr
    bag = tmp_path / "bag"
    run = subprocess.run(
        [python, "-m", "microwalk_ros.ros.bringup", "--duration", "2", "--out", str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    n = int(run.stdout.split("(")[-1].split()[0])
    figure("first bringup of a colcon install: odometry messages in 2 s", n)
    assert n >= 1500 and "kernels ready in" in run.stderr
