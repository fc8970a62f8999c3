"""The recorder node: time histories and peaks of an episode.

It subscribes to every loop topic, and when the plant's ``episode_end`` has
arrived together with all the samples it announces, it publishes the peaks
summary on ``peaks`` (std_msgs/String, JSON, transient-local): ``drift_m`` and
``accel_m_s2`` (peak |drift| and |absolute floor acceleration| per story),
``force_N`` (peak |command|), ``stable`` (false when the plant stopped a
diverging response), ``samples``, ``reason``, ``diverged_at``,
``saturated_samples``, ``complete``.  An std_msgs/Empty on ``peaks_request``
asks for the summary of what has been recorded so far.  With ``output_dir``
set it writes ``summary.json`` and ``histories.csv`` there.
"""

import json

from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Empty, String

from . import topics
from .executor import spin_node
from .messages import (
    MessageError, read_floor_acceleration, read_force, read_ground, read_state)
from .params import check_recorder, ParameterSet, RECORDER_SPECS
from .params import recorder_defaults
from .recording import EpisodeLog, RecordingError, write_files


class RecorderNode(Node):
    """Records the episode and summarises its peaks."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self._peaks_pub = self.create_publisher(String, topics.PEAKS, topics.LATCHED_QOS)
        self._log = None
        self._params = ParameterSet(
            self, RECORDER_SPECS, recorder_defaults(), check_recorder,
            self._configure)
        building = self._params.config.common.building
        n, r = building.n, building.r
        self._end = None
        self._result = None
        self.done = Future()
        """Completed with the EpisodeResult when the episode is recorded."""
        inputs = (
            (JointState, topics.STATE, 'state', lambda m: read_state(m, n)),
            (JointState, topics.FLOOR_ACCELERATION, 'accel',
             lambda m: read_floor_acceleration(m, n)),
            (Imu, topics.GROUND_ACCELERATION, 'ground', read_ground),
            (JointState, topics.ACTUATOR_COMMAND, 'command',
             lambda m: read_force(m, r, topics.ACTUATOR_COMMAND)),
            (JointState, topics.APPLIED_FORCE, 'applied', lambda m: read_force(m, r)),
        )
        self._subs = [
            self.create_subscription(
                msg_type, topic, self._receiver(channel, read), topics.LOOP_QOS)
            for msg_type, topic, channel, read in inputs]
        self._subs.append(self.create_subscription(
            String, topics.EPISODE_END, self._on_end, topics.LATCHED_QOS))
        self._subs.append(self.create_subscription(
            Empty, topics.PEAKS_REQUEST, self._on_request, topics.LOOP_QOS))

    @property
    def result(self):
        """The EpisodeResult once the episode is recorded, else None."""
        return self._result

    def _configure(self, config, changed):
        self._config = config
        if self._log is None:
            common = config.common
            self._log = EpisodeLog(common.building.n, common.building.r, common.period_ns)

    def _receiver(self, channel, read):
        def receive(msg):
            try:
                stamp, values = read(msg)
            except MessageError as error:
                self.get_logger().error(f'{error}: sample not recorded')
                return
            self._log.add(channel, stamp, values)
            if self._end is not None:
                self._try_finish()
        return receive

    def _on_end(self, msg):
        try:
            end = json.loads(msg.data)
            end = {'samples': int(end['samples']), 'reason': str(end['reason']),
                   'saturated_samples': int(end.get('saturated_samples', 0))}
        except (ValueError, KeyError, TypeError) as error:
            self.get_logger().error(f'episode_end: unreadable {msg.data!r} ({error})')
            return
        self._end = end
        self._try_finish()

    def _try_finish(self):
        if self._result is not None or self._log.count() < self._end['samples']:
            return
        try:
            result = self._log.result(**self._end)
        except RecordingError as error:
            self.get_logger().error(f'episode not recorded: {error}')
            self._end = None
            return
        self._result = result
        self._publish(result.summary(), complete=True)
        log = self.get_logger().info if result.stable else self.get_logger().error
        peaks = result.peaks()
        log(f'episode {result.reason}: {result.samples} samples, peak drift '
            f"{max(peaks['drift_m'], default=0.0):.4g} m, peak accel "
            f"{max(peaks['accel_m_s2'], default=0.0):.4g} m/s^2, peak force "
            f"{peaks['force_N']:.4g} N" + ('' if result.stable else ', UNSTABLE (diverged)'))
        if self._config.output_dir:
            try:
                paths = write_files(self._config.output_dir, result)
            except OSError as error:
                self.get_logger().error(f'output_dir {self._config.output_dir!r}: {error}')
            else:
                self.get_logger().info(f"wrote {', '.join(str(p) for p in paths)}")
        self.done.set_result(result)

    def _on_request(self, msg):
        if self._result is not None:
            self._publish(self._result.summary(), complete=True)
            return
        try:
            summary = self._log.result(reason='running').summary()
        except RecordingError as error:
            self.get_logger().error(f'peaks_request: {error}')
            return
        self._publish(summary, complete=False)

    def _publish(self, summary, complete):
        self._peaks_pub.publish(String(data=json.dumps({**summary, 'complete': complete})))


def main(args=None):
    """Run the recorder node."""
    spin_node(RecorderNode, args)


if __name__ == '__main__':
    main()
