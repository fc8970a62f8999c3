"""The executor choice: EventsExecutor by default, a clean fallback, and nothing else."""

import pytest

from conftest import require_rclpy

require_rclpy()

from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402

from delay_lqr_ros.nodes import executor  # noqa: E402


def test_default_is_the_events_executor_where_rclpy_has_it(ros_context):
    made = executor.make_executor(context=ros_context)
    try:
        if executor.EventsExecutor is None:
            assert isinstance(made, SingleThreadedExecutor)
        else:
            assert type(made).__name__ == 'EventsExecutor'
    finally:
        made.shutdown()


def test_events_falls_back_to_single_threaded(monkeypatch, ros_context):
    monkeypatch.setattr(executor, 'EventsExecutor', None)
    made = executor.make_executor('events', context=ros_context)
    assert isinstance(made, SingleThreadedExecutor)
    made.shutdown()


def test_other_kinds(ros_context):
    single = executor.make_executor('single', context=ros_context)
    multi = executor.make_executor('multi', context=ros_context)
    assert isinstance(single, SingleThreadedExecutor)
    assert isinstance(multi, MultiThreadedExecutor)
    single.shutdown()
    multi.shutdown()
    with pytest.raises(ValueError, match="executor: expected one of .*, got 'fast'"):
        executor.make_executor('fast', context=ros_context)
