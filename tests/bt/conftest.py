"""Fixtures for the behaviour-tree tests."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import py_trees
import pytest

from staxbt.bt.registry import NodeRegistry

from bt_support import EventLog, FakeClock, Runner, make_registry


@pytest.fixture(autouse=True)
def clean_blackboard() -> Iterator[None]:
    """py_trees' blackboard is process-global: give every test an empty one."""
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def log() -> EventLog:
    return EventLog()


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def registry(log: EventLog, clock: FakeClock) -> NodeRegistry:
    return make_registry(log, clock)


@pytest.fixture
def run(registry: NodeRegistry, log: EventLog) -> Callable[[str], Runner]:
    """``run(xml)`` loads the XML with the test registry and returns a :class:`Runner`."""
    return lambda xml: Runner(xml, registry, log)
