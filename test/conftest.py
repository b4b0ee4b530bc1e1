"""Test environment: DDS stays on this host, every test process has its own domain and log dir."""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(20 + os.getpid() % 80))
if "ROS_LOG_DIR" not in os.environ:  # a log dir of this run's own, removed when it ends
    _log_dir = tempfile.mkdtemp(prefix="microwalk-roslog-")
    os.environ["ROS_LOG_DIR"] = _log_dir
    atexit.register(shutil.rmtree, _log_dir, ignore_errors=True)
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
# a result cache of this run's own: no test reads what an earlier run (or the user) kept
_cache_dir = tempfile.mkdtemp(prefix="microwalk-cache-")
os.environ["MICROWALK_CACHE_DIR"] = _cache_dir
atexit.register(shutil.rmtree, _cache_dir, ignore_errors=True)

from microwalk_ros.io.config import load_robot  # noqa: E402
from microwalk_ros.studies.facts import speed  # noqa: E402, F401 - the tests' speed is the paper checks'

REPO = Path(__file__).resolve().parents[1]


def one_axis(robot_yaml: str) -> str:
    """A robot YAML's text without ``legs.forward_frequency_ratio``: legs as stiff forward as vertically.

    Its free foot then moves on a line, and the free z/y ratio is the actuation ratio.
    """
    lines, out, skipping = robot_yaml.splitlines(keepends=True), [], False
    for line in lines:
        if line.startswith("  forward_frequency_ratio:"):
            skipping = not line.rstrip().endswith("}")  # a block entry runs on over its indented lines
            continue
        if skipping and line.startswith("    "):
            continue
        skipping = False
        out.append(line)
    return "".join(out)


@pytest.fixture(scope="session")
def proto_80mm():
    return load_robot("proto_80mm")


@pytest.fixture(scope="session")
def proto_30mm():
    return load_robot("proto_30mm")


@pytest.fixture
def context():
    """An rclpy context of the test's own, on a DDS domain of its own."""
    import rclpy
    from rosproc import fresh_domain

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def figure(record_property):
    """Record a figure the test measured (pytest's ``record_property``); the run's summary
    lists them all, so the figures a note quotes come from the test command itself,
    passing or not."""

    def record(label: str, value) -> None:
        record_property("figure", f"{label}: {_rounded(value)}")

    return record


def _rounded(value) -> str:
    import numpy as np

    if isinstance(value, str):
        return value
    arr = np.asarray(value, dtype=float)
    text = np.array2string(arr, precision=3, separator=", ", floatmode="maxprec", suppress_small=True)
    return text if arr.ndim else f"{float(arr):.4g}"


def pytest_terminal_summary(terminalreporter) -> None:
    lines = []
    for outcome in ("passed", "failed", "xfailed", "xpassed"):
        for rep in terminalreporter.stats.get(outcome, []):
            if getattr(rep, "when", None) != "call":
                continue
            for key, text in rep.user_properties:
                if key == "figure":
                    lines.append(f"{rep.nodeid.split('::')[-1]} [{outcome}] {text}")
    if lines:
        terminalreporter.write_sep("=", "figures the tests measured")
        for line in lines:
            terminalreporter.write_line(line)
