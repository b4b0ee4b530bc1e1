"""What every microwalk node shares: a host-local DDS default, QoS, a main that never tracebacks."""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from ..io.bag import Qos


def report(line: str) -> None:
    """Write one line to stderr in a single ``write()``.

    The nodes bringup starts share its stderr. Under ``PYTHONUNBUFFERED`` (or ``-u``) stderr
    writes through, and ``print`` writes a line's text and its newline in two calls, so one
    node's line could land between another's text and newline.
    """
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def local_dds_defaults() -> None:
    """Keep DDS discovery on this host unless the user chose otherwise (set before rclpy.init).

    Outside a sourced ROS 2 install (the PyPI wheels in a venv) the interface packages
    live under this interpreter's prefix, which the ament index then looks in.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


def read_at_start(node, names) -> None:
    """Refuse run-time changes of parameters ``node`` reads once, at start: accepted, they would be ignored."""
    from rcl_interfaces.msg import SetParametersResult

    fixed = set(names)

    def check(params) -> SetParametersResult:
        hit = [p.name for p in params if p.name in fixed]
        if hit:
            reason = f"{', '.join(hit)}: read when the node starts; restart it with the new value"
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def declare(node, name: str, default, descriptor) -> None:
    """Declare a parameter; a list one given as ``-p name:=[]`` becomes an empty list of its type.

    ROS 2 parses ``[]`` as an array of no type, which rclpy stores as unset and then refuses
    to read (``ParameterUninitializedException``, a traceback at start-up); the node's own
    checks then see the empty list and say what it must hold.
    """
    from rclpy.exceptions import ParameterUninitializedException
    from rclpy.parameter import Parameter

    _integers_as_doubles(node, name, default)
    if not getattr(node, "_microwalk_integers_as_doubles", False):  # once per node: changes at run time
        node._microwalk_integers_as_doubles = True
        node.add_pre_set_parameters_callback(lambda params: _doubles(node, params))
    node.declare_parameter(name, default, descriptor)
    if not isinstance(default, list) or not default:
        return
    try:
        node.get_parameter(name)
    except ParameterUninitializedException:
        typed = {float: Parameter.Type.DOUBLE_ARRAY, int: Parameter.Type.INTEGER_ARRAY, bool: Parameter.Type.BOOL_ARRAY}
        node.set_parameters([Parameter(name, typed.get(type(default[0]), Parameter.Type.STRING_ARRAY), [])])


def _integers_as_doubles(node, name: str, default) -> None:
    """A ROS user types ``-p frequency:=-5`` for a double parameter: take the integer as a double.

    ROS 2 parses ``-5`` as an integer and rclpy then refuses it for a double parameter
    (a type error that does not say what is wrong with the value); the node's own
    check then judges the number.
    """
    from rclpy.parameter import Parameter

    overrides = getattr(node, "_parameter_overrides", {})
    given = overrides.get(name)
    if given is None:
        return
    if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    elif (
        isinstance(default, list)
        and default
        and isinstance(default[0], float)
        and given.type_ == Parameter.Type.INTEGER_ARRAY
    ):
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in given.value])


def _doubles(node, params: list) -> list:
    """``ros2 param set /node rate 2``: an integer for a declared double is taken as a double."""
    from rclpy.parameter import Parameter

    out = []
    for p in params:
        try:
            declared = node.get_parameter(p.name).type_
        except Exception:  # noqa: BLE001 - undeclared, or declared without a value yet (an empty list)
            declared = None
        if declared == Parameter.Type.DOUBLE and p.type_ == Parameter.Type.INTEGER:
            p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        elif declared == Parameter.Type.DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
            p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        out.append(p)
    return out


GIL_SWITCH_INTERVAL_S = 2e-4  # a timing thread waits at most this long for the GIL


def short_pauses() -> None:
    """Keep the process's stalls shorter than a 1 kHz tick (call once, after start-up).

    Two things stall a Python thread for milliseconds: waiting for the GIL while another
    thread runs (Python's default switch interval is 5 ms), and a full garbage collection
    over every object the imports created (numba, rclpy, numpy). A 0.2 ms switch interval
    bounds the first; freezing the start-up objects out of the collector bounds the second
    (``python bench/realtime.py`` shows the overruns and the drift).
    """
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    gc.collect()
    gc.freeze()


def qos_profile(q: Qos):
    """rclpy QoSProfile of a bag :class:`~microwalk_ros.io.bag.Qos`."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=max(1, q.depth),
        history=HistoryPolicy.KEEP_LAST if q.history == "keep_last" else HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE if q.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if q.durability == "transient_local" else DurabilityPolicy.VOLATILE,
    )


def make_executor():
    """A single-threaded executor: each node does its timing-critical work in its own
    thread, and one executor thread keeps GIL contention and callback overhead lowest.
    (rclpy's experimental events executor does not return from spin on SIGINT here.)"""
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


@contextmanager
def ending_on_shutdown(context) -> Iterator[None]:
    """Treat an rcl failure as the shutdown it is when ``context`` has been shut down.

    SIGINT/SIGTERM shut the context down from rclpy's signal handling while a callback or
    a node's own thread is inside an rcl call; that call then raises ``RCLError`` (or a
    plain ``RuntimeError`` from a take). Raised while the context is still alive, it is a
    real failure and propagates.
    """
    try:
        yield
    except RuntimeError:  # RCLError, and rclpy's "context is not valid" from a take or publish
        if context.ok():
            raise


def ros_main(node_class, argv: list[str] | None = None, **kwargs) -> int:
    """Init rclpy, build the node (config errors: one line, exit 2), spin until SIGINT/SIGTERM."""
    local_dds_defaults()
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import uninstall_signal_handlers

    from ..io.bag import BagError
    from ..io.config import ConfigError

    args = sys.argv if argv is None else argv
    try:
        rclpy.init(args=args)
    except RCLError as exc:  # a bad --ros-args, an unreadable --params-file
        report(f"{node_class.__name__}: error: {str(exc).split(', at ')[0]}")
        return 2
    node = None
    stopped = False
    try:
        try:
            node = node_class(**kwargs)
        except (ConfigError, BagError, ValueError) as exc:
            report(f"{node_class.__name__}: error: {exc}")
            return 2
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:  # outside a declared range
            report(f"{node_class.__name__}: error: {str(exc).splitlines()[0]}")
            return 2
        except KeyboardInterrupt:
            return 130
        short_pauses()
        if hasattr(node, "start"):
            node.start()
        executor = make_executor()
        executor.add_node(node)
        try:
            with ending_on_shutdown(node.context):  # a signal inside a callback
                executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        if hasattr(node, "stop"):  # before the exit code: stopping may find a failure (the recorder's loss)
            stopped = True
            node.stop()
        return int(getattr(node, "exit_code", 0))
    finally:
        if node is not None:
            if hasattr(node, "stop") and not stopped:  # an error path
                node.stop()
            node.destroy_node()
        rclpy.try_shutdown()  # the signal may have shut the context down already
        uninstall_signal_handlers()
