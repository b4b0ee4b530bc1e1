"""Helpers for ROS integration tests: nodes in their own processes, on a test's own DDS domain."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import rclpy

_NEXT_DOMAIN = [os.getpid() % 97]


def fresh_domain() -> int:
    """A DDS domain of its own for each test: 1-101 (safe on Linux), never the process default."""
    default = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    while True:
        _NEXT_DOMAIN[0] = _NEXT_DOMAIN[0] % 101 + 1
        if _NEXT_DOMAIN[0] != default:
            return _NEXT_DOMAIN[0]


def node_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def start_node(module: str, domain: int, params: dict | None = None, **popen) -> subprocess.Popen:
    args = [sys.executable, "-m", f"microwalk_ros.ros.{module}"]
    if params:
        args.append("--ros-args")
        for k, v in params.items():
            args += ["-p", f"{k}:={v}"]
    return subprocess.Popen(
        args, env=node_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen
    )


def stop_node(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> tuple[int, str, str]:
    """Send ``sig`` (None: just wait) and collect the exit code and output."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


@contextmanager
def client(domain: int, name: str = "microwalk_test_client"):
    """An rclpy context and node of the test process on ``domain``."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    try:
        yield node, ctx
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def spin_until(node, ctx, predicate, timeout: float) -> bool:
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    t_end = time.monotonic() + timeout
    try:
        while time.monotonic() < t_end:
            if predicate():
                return True
            ex.spin_once(timeout_sec=0.05)
        return predicate()
    finally:
        ex.remove_node(node)


def call(node, ctx, srv_type, name: str, request, timeout: float = 20.0):
    cli = node.create_client(srv_type, name)
    assert spin_until(node, ctx, cli.service_is_ready, timeout), f"service {name} not available"
    fut = cli.call_async(request)
    assert spin_until(node, ctx, fut.done, timeout), f"service {name} did not answer"
    return fut.result()
