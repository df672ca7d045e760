"""Fixtures for the ROS 2 tests: an isolated domain with localhost-only discovery."""

from __future__ import annotations

import importlib.util

import pytest

HAVE_RCLPY = importlib.util.find_spec("rclpy") is not None
requires_rclpy = pytest.mark.skipif(
    not HAVE_RCLPY, reason="rclpy (ROS 2 Jazzy from PyPI, extra 'ros') is not importable"
)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A free ROS domain id, set with localhost discovery in this test's environment only."""
    from ros_nodes.launch import free_domain_id

    domain = free_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return domain
