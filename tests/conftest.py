"""Shared pytest fixtures for the ctr test suite.

- Tests run headless (MPLBACKEND=Agg, set before anything imports matplotlib).
- Run outside scripts/test, the session still gets its own ROS_DOMAIN_ID and
  keeps DDS discovery on this machine; processes the tests start inherit it.
- ``rclpy_context``: a fresh, initialised rclpy Context per test, shut down after.
- ``make_node``: create nodes in that context; they are destroyed after the test.
- ``spin_until``: spin an executor until a condition holds or a timeout passes.
"""

from __future__ import annotations

import os
import time
from typing import Callable

import pytest

os.environ["MPLBACKEND"] = "Agg"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")


#: Reruns of a failed test that depends on DDS discovery and scheduling (marker ``ros``).
ROS_RERUNS = 1


def pytest_collection_modifyitems(items):
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.flaky(reruns=ROS_RERUNS, reruns_delay=1))


@pytest.fixture
def rclpy_context():
    """An initialised ``rclpy.context.Context`` of its own, shut down after the test.

    Pass it on: ``rclpy.create_node(name, context=ctx)``,
    ``SingleThreadedExecutor(context=ctx)``.
    """
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


@pytest.fixture
def make_node(rclpy_context):
    """Factory: ``make_node(name, **kwargs)`` -> Node in ``rclpy_context``."""
    import rclpy

    nodes = []

    def _make(name: str, **kwargs):
        node = rclpy.create_node(name, context=rclpy_context, **kwargs)
        nodes.append(node)
        return node

    yield _make
    for node in reversed(nodes):
        node.destroy_node()


@pytest.fixture
def spin_until():
    """``spin_until(executor, predicate, timeout=5.0) -> bool``.

    Spins ``executor`` in small steps until ``predicate()`` is true (returns
    True) or ``timeout`` seconds of wall time pass (returns False).
    """

    def _spin(executor, predicate: Callable[[], bool], timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.05)
        return True

    return _spin
