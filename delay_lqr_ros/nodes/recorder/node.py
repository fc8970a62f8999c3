"""The recorder node: time histories and peaks of an episode.

It subscribes to every loop topic, and when the plant's ``episode_end`` has
arrived together with all the samples it announces, it publishes the peaks
summary on ``peaks`` (std_msgs/String, JSON, transient-local): ``drift_m`` and
``accel_m_s2`` (peak |drift| and |absolute floor acceleration| per story),
``force_N`` (peak |command|), ``stable`` (false when the plant stopped a
diverging response), ``samples``, ``reason``, ``diverged_at``,
``saturated_samples``, ``dropped`` (the messages the plant and the recorder
dropped, see :mod:`..faults`), ``error`` (why a failed run ended), ``complete``.
It takes the loop topics serialized, keeps the bytes, and reads them (see
:mod:`..wire`) :data:`READ_EVERY` messages of a topic at a time, and when the
episode end is in or a summary is requested: a message it cannot use is
dropped and counted then.  An std_msgs/Empty on ``peaks_request``
asks for the summary of what has been recorded so far.  With ``output_dir``
set when the node starts, it streams every message it receives into the ROS 2
bag ``bag/`` there (MCAP; see :mod:`.bag`), and at the end of the episode
writes ``summary.json`` and ``histories.csv`` (see :mod:`.files`) into
``output_dir`` and closes the bag; a node destroyed before the end closes the
bag with the messages received so far.

Real-time mode (``mode: realtime``): the histories are relative to the
episode start that the plant reports, a sample without a command counts as
zero command, and the summary has a ``realtime`` entry (see
:class:`.log.RealtimeLog`): tick jitter, late samples, missed ticks,
command-to-release and release-to-arrival delays, watchdog and command gaps.
Once ``episode_end`` is in, it waits up to ``FINISH_GRACE`` for the command
answering the last sample.
"""

from dataclasses import replace
import json
import os
import pathlib

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Empty, String

from .bag import BagError, BagRecorder
from .files import BAG_DIR, write_files
from .log import CHANNELS, EpisodeLog, RealtimeLog, RecordingError
from .. import topics
from ..diagnostics import Health
from ..executor import spin_node
from ..faults import InputGuard, MONOTONIC, STRICT
from ..messages import read_floor_acceleration, read_force, read_ground, read_state
from .. import wire
from .params import check_recorder, RECORDER_SPECS
from ..common_params import REALTIME
from ..parameters import ParameterSet
from ...core.setup_check import MAX_DELAY_PERIODS

FINISH_GRACE = 0.5
"""Real-time mode: longest wait [s, wall clock] for the last command after episode_end."""

READ_EVERY = 1024
"""Messages of a channel kept serialized until they are read together: reading many at once is
cheap per message, and the values take a sixth of the memory of the bytes."""


class RecorderNode(Node):
    """Records the episode and summarises its peaks."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self._peaks_pub = self.create_publisher(String, topics.PEAKS, topics.LATCHED_QOS)
        self._log = None
        self._guard = InputGuard(self.get_logger())
        self._plant_end = {}
        self._params = ParameterSet(self, RECORDER_SPECS, check_recorder, self._configure)
        # A bag only when there is somewhere to write it: it costs a clock reading and a write
        # per message.
        self._bag = self._open_bag(self._params.config.output_dir)
        output_dir = self._params.config.output_dir
        self.get_logger().info(
            f'at the end of the episode: summary.json, histories.csv and the bag go to '
            f'{os.path.abspath(output_dir)}' if output_dir else
            "output_dir is '': the episode is kept in memory (the peaks topic), no files "
            'are written')
        building = self._params.config.common.building
        n, r = building.n, building.n_actuators
        self._end = None
        self._graced = False
        self._result = None
        self.done = Future()
        """Completed with the EpisodeResult when the episode is recorded."""
        inputs = (
            (topics.STATE, 'state', wire.state_format(n), lambda m: read_state(m, n)),
            (topics.FLOOR_ACCELERATION, 'accel', wire.floor_acceleration_format(n),
             lambda m: read_floor_acceleration(m, n)),
            (topics.GROUND_ACCELERATION, 'ground', wire.ground_format(), read_ground),
            (topics.ACTUATOR_COMMAND, 'command', wire.force_format(r),
             lambda m: read_force(m, r, topics.ACTUATOR_COMMAND)),
            (topics.APPLIED_FORCE, 'applied', wire.force_format(r), lambda m: read_force(m, r)),
        )
        # Stamp windows (see ..faults): a sampled topic within one period of its last stamp;
        # the applied forces within the longest delay (a delay set longer moves them ahead).
        period = self._params.config.common.period_ns
        self._inputs = {
            channel: (topic, layout, layout.reader(read),
                      *((MONOTONIC, (MAX_DELAY_PERIODS + 1) * period)
                        if topic == topics.APPLIED_FORCE else (STRICT, period)))
            for topic, channel, layout, read in inputs}
        self._received = {channel: [] for channel in CHANNELS}
        """Messages of each channel received and not read yet (serialized)."""
        self._read = dict.fromkeys(CHANNELS, 0)
        self._subs = [
            self._subscribe(layout.msg_type, topic, self._receiver(channel), topics.LOOP_QOS,
                            raw=True)
            for topic, channel, layout, _ in inputs]
        self._subs.append(self._subscribe(
            String, topics.EPISODE_END, self._on_end, topics.LATCHED_QOS))
        self._subs.append(self.create_subscription(
            Empty, topics.PEAKS_REQUEST, self._on_request, topics.LOOP_QOS))
        self._health = Health(self, self._guard, lambda: {
            'episode': 'recorded' if self._result is not None else
            'ended' if self._end is not None else 'recording',
            'unread_messages': sum(map(len, self._received.values()))})

    def _open_bag(self, output_dir):
        if not output_dir:
            return None
        try:
            return BagRecorder(pathlib.Path(output_dir) / BAG_DIR)
        except (OSError, BagError) as error:
            self.get_logger().error(f'output_dir {output_dir!r}: no bag ({error})')
            return None

    def _subscribe(self, msg_type, topic, callback, qos, raw=False):
        if self._bag is None:
            return self.create_subscription(msg_type, topic, callback, qos, raw=raw)
        return self._bag.subscribe(self, msg_type, topic, callback, qos, raw=raw)

    def destroy_node(self):
        """Close the bag if the episode did not close it (its messages so far), then destroy."""
        if self._bag is not None and not self._bag.closed:
            try:
                self._bag.close()
            except BagError as error:
                self.get_logger().error(str(error))
        super().destroy_node()

    @property
    def result(self):
        """The EpisodeResult once the episode is recorded, else None."""
        return self._result

    def _configure(self, config, changed):
        self._config = config
        if self._log is None:
            common = config.common
            log = RealtimeLog if config.mode == REALTIME else EpisodeLog
            self._log = log(common.building.n, common.building.n_actuators, common.period_ns)

    @property
    def dropped(self):
        """Messages dropped so far, ``{topic: {reason: count}}`` (counted when read)."""
        return self._guard.dropped

    def _receiver(self, channel):
        received = self._received[channel]
        keep = received.append

        def receive(data):
            keep(data)
            if len(received) >= READ_EVERY:
                self._read_channel(channel)
            if self._end is not None:
                self._try_finish()
        return receive

    def _read_channel(self, channel):
        """Read the messages of a channel received and not read yet into the log."""
        received = self._received[channel]
        if not received:
            return
        topic, layout, reader, order, step = self._inputs[channel]
        stamps, values = self._guard.read_many(topic, layout, reader, received, order, step)
        self._read[channel] += len(received)
        received.clear()
        self._log.extend(channel, stamps, values)

    def _read_received(self):
        """Read the messages received and not read yet into the log."""
        for channel in CHANNELS:
            self._read_channel(channel)

    def _all_received(self, samples):
        """Return True if every channel has received ``samples`` messages (read or not)."""
        return all(self._read[c] + len(self._received[c]) >= samples for c in CHANNELS)

    def _on_end(self, msg):
        try:
            end = json.loads(msg.data)
            end = {'samples': int(end['samples']), 'reason': str(end['reason']),
                   'saturated_samples': int(end.get('saturated_samples', 0))}
        except (ValueError, KeyError, TypeError) as error:
            self.get_logger().error(f'episode_end: unreadable {msg.data!r} ({error})')
            return
        plant = json.loads(msg.data)
        dropped = plant.get('dropped')
        self._plant_end = {'dropped': dropped if isinstance(dropped, dict) else {},
                           'error': plant.get('error'),
                           'force_limit': float(plant.get('force_limit', 0.0))}
        if self._config.mode == REALTIME:
            end['realtime'] = plant.get('realtime')
            self._grace = self.create_timer(
                FINISH_GRACE, self._on_grace, clock=Clock(clock_type=ClockType.SYSTEM_TIME))
        self._end = end
        self._try_finish()

    def _on_grace(self):
        self._grace.cancel()
        self._graced = True
        if self._end is not None:
            self._try_finish()

    def _try_finish(self):
        if self._result is not None:
            return
        # Lockstep: every channel has a message per sample (a cheap count before reading).
        if self._config.mode != REALTIME and not self._all_received(self._end['samples']):
            return
        self._read_received()
        if self._log.count() < self._end['samples']:
            return
        if (self._config.mode == REALTIME and not self._graced
                and not self._log.commanded(self._end['samples'] - 1)):
            return
        try:
            result = self._log.result(**self._end)
        except RecordingError as error:
            self.get_logger().error(f'episode not recorded: {error}')
            self._end = None
            return
        result = replace(result, **self._faults())
        self._result = result
        summary = result.summary()
        self._publish(summary, complete=True)
        failed = not result.stable or result.reason != 'completed'
        log = self.get_logger().error if failed else self.get_logger().info
        log(f'episode {result.reason}: {result.samples} samples, peak drift '
            f"{max(summary['drift_m'], default=0.0):.4g} m, peak accel "
            f"{max(summary['accel_m_s2'], default=0.0):.4g} m/s^2, peak force commanded "
            f"{summary['commanded_force_N']:.4g} N, applied {summary['applied_force_N']:.4g} N"
            + ('' if result.stable else ', UNSTABLE (diverged)')
            + (f', {result.saturated_samples} saturated' if result.saturated_samples else '')
            + (f', dropped {result.dropped}' if result.dropped else ''))
        if self._config.output_dir:
            try:
                paths = write_files(self._config.output_dir, result, self._bag)
            except (OSError, BagError) as error:
                self.get_logger().error(f'output_dir {self._config.output_dir!r}: {error}')
            else:
                self.get_logger().info(f"wrote {', '.join(str(p) for p in paths)}")
        self.done.set_result(result)

    def _on_request(self, msg):
        if self._result is not None:
            self._publish(self._result.summary(), complete=True)
            return
        self._read_received()
        try:
            summary = self._log.result(reason='running').summary()
        except RecordingError as error:
            self.get_logger().error(f'peaks_request: {error}')
            return
        self._publish(summary, complete=False)

    def _faults(self):
        """Return the drops of the plant and the recorder and the plant's error."""
        dropped = {'plant': self._plant_end.get('dropped'), 'recorder': self._guard.dropped}
        return {'dropped': {node: counts for node, counts in dropped.items() if counts},
                'error': self._plant_end.get('error'),
                'force_limit': self._plant_end.get('force_limit', 0.0)}

    def _publish(self, summary, complete):
        self._peaks_pub.publish(String(data=json.dumps(
            {**summary, **self._faults(), 'complete': complete})))


def main(args=None):
    """Run the recorder node."""
    spin_node(RecorderNode, args)


if __name__ == '__main__':
    main()
