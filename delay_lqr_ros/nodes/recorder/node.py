"""The recorder node: time histories and peaks of an episode.

It subscribes to every loop topic (read as :mod:`.channels` says), and when
the plant's ``episode_end`` has arrived together with all the samples it
announces, it publishes the peaks summary on ``peaks`` (std_msgs/String,
JSON, transient-local; see :mod:`.ending`): ``drift_m`` and ``accel_m_s2``
(peak |drift| and |absolute floor acceleration| per story), ``force_N``
(peak |command|), ``stable`` (false when the plant stopped a diverging
response), ``samples``, ``reason``, ``diverged_at``, ``saturated_samples``,
``dropped`` (the messages the plant and the recorder dropped, see
:mod:`..common.faults`, and those the controller and the delay node report on /diagnostics,
:class:`..common.diagnostics.PeerDrops`), ``error`` (why a failed run ended), ``complete``.
An std_msgs/Empty on ``peaks_request`` asks for the summary of what has
been recorded so far.  With ``output_dir`` set when the node starts, it
streams every message it receives into the ROS 2 bag ``bag/`` there (MCAP;
see :mod:`.bag`), and at the end of the episode writes ``summary.json`` and
``histories.csv`` (see :mod:`.files`) into ``output_dir`` and closes the
bag; a node destroyed before the end closes the bag with the messages
received so far.  An ``output_dir`` holding another episode's result is
refused (the node does not configure) unless ``overwrite``; the summary lists
the files written whole, and one that cannot be written makes it incomplete
and the exit status 1.  A flood is capped per sample (see :mod:`.channels`).

Real-time mode (``mode: realtime``): the histories are relative to the
episode start that the plant reports, a sample without a command counts as
zero command, and the summary has a ``realtime`` entry (see
:class:`delay_lqr_ros.core.episode_log.RealtimeLog`): tick jitter, late samples, missed ticks,
command-to-release and release-to-arrival delays, watchdog and command gaps.
"""

import os
import pathlib
import time

from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from std_msgs.msg import Empty, String

from .adaptive_delay import AdaptiveDelayChannel
from .bag import BagError, BagRecorder
from .channels import LoopChannels
from .ending import EpisodeEnding
from .files import BAG_DIR, prepare_output_dir
from .params import check_recorder, RECORDER_SPECS
from ..common.diagnostics import PeerDrops
from ..common.executor import spin_node
from ..common.loop_node import LoopNode
from ..common.params import REALTIME
from ..common.readiness import Readiness
from ..transport import topics
from ...core.episode_log import EpisodeLog, RealtimeLog

SILENCE_CHECK = 0.5
"""Wall-clock period [s] of the check for a loop that fell silent."""


class RecorderNode(AdaptiveDelayChannel, LoopChannels, EpisodeEnding, LoopNode):
    """Records the episode and summarises its peaks."""

    def __init__(self, **kwargs):
        self._bag = None
        self._result = None
        self._arrivals = 0
        self.exit_status = 0
        """What the process should exit with: 1 if the files are incomplete or not written."""
        super().__init__('recorder', **kwargs)

    def configure_loop(self):
        """Open the bag (with ``output_dir``) and subscribe to every loop topic."""
        self._peaks_pub = self.guarded_publisher(String, topics.PEAKS, topics.LATCHED_QOS)
        self._log = None
        self._plant_end = {}
        self._peer_drops = PeerDrops(self, on_final=self._try_finish)
        params = self.parameters(RECORDER_SPECS, check_recorder, self._configure)
        output_dir = params.config.output_dir
        self._prepared = None
        if output_dir:
            self._prepare(output_dir)  # a refusal: the node is not configured, the reason logged
        # A bag only when there is somewhere to write it: it costs a clock reading and a write
        # per message.
        self._bag = self._open_bag(output_dir)
        self.get_logger().info(
            f'at the end of the episode: summary.json, histories.csv and the bag go to '
            f'{os.path.abspath(output_dir)}' if output_dir else
            "output_dir is '': the episode is kept in memory (the peaks topic), no files "
            'are written')
        building = params.config.common.building
        n_stories, n_actuators = building.n_stories, building.n_actuators
        self._end = None
        self._answer = None
        """The last answer to peaks_request: (samples it has, None once recorded; its JSON)."""
        self._graced = False
        self._finish_timer = self._grace = None
        self._result = None
        self._arrivals = self._arrivals_seen = 0
        self._last_arrival = time.monotonic()
        self._silence_timer = self.create_timer(
            SILENCE_CHECK, self._on_silence_check, clock=Clock(clock_type=ClockType.SYSTEM_TIME))
        self.done = Future()
        """Completed with the EpisodeResult when the episode is recorded."""
        inputs = self._open_channels(n_stories, n_actuators, params.config.common.period_ns)
        # In real time the loop topics are taken every POLL_PERIOD (see ..common.polled): a
        # flood on one cannot hold up the executor that a one-process loop shares.
        polled = params.config.mode == REALTIME
        self._subs = [
            self._subscribe(layout.msg_type, topic, self._receiver(channel), topics.LOOP_QOS,
                            raw=True, admit=self._admitter(channel), polled=polled)
            for topic, channel, layout, _ in inputs]
        self._subs.append(self._subscribe(
            String, topics.EPISODE_END, self._on_end, topics.LATCHED_QOS))
        self.readiness = Readiness(self, [
            (sub.topic_name, lambda sub=sub: sub.get_publisher_count() >= 1)
            for sub in self._subs])
        self._subscribe_adaptive_delay(polled)
        self._subs.append(self.create_subscription(
            Empty, topics.PEAKS_REQUEST, self._on_request, topics.LOOP_QOS))
        self._latencies = {}
        """The plant's arrival latencies [ns] by arrival index (real time)."""
        self._subs.append(self.create_subscription(
            String, topics.ARRIVAL_LATENCIES, self._on_latencies, topics.LOOP_QOS))

    def health_values(self):
        """Return the recorder's entries of its /diagnostics status."""
        return {'episode': 'recorded' if self._result is not None else
                'ended' if self._end is not None else 'recording',
                'unread_messages': sum(map(len, self._received.values()))}

    def ready_to_stop(self):
        """Return True once the episode is recorded (or nothing arrived)."""
        return self._result is not None or not self._arrivals

    def _prepare(self, output_dir):
        """Refuse an output_dir holding a result (ResultExists), or clear it with overwrite."""
        try:
            prepare_output_dir(output_dir, self._config.overwrite)
        except OSError as error:
            raise ValueError(f'output_dir {output_dir!r}: cannot remove the result there '
                             f'({error})') from error
        self._prepared = output_dir

    def _open_bag(self, output_dir):
        self._no_bag = {}
        if not output_dir:
            return None
        try:
            return BagRecorder(pathlib.Path(output_dir) / BAG_DIR)
        except (OSError, BagError) as error:
            self.get_logger().error(f'output_dir {output_dir!r}: no bag ({error})')
            self._no_bag = {BAG_DIR: f'not opened ({error})'}
            return None

    def _subscribe(self, msg_type, topic, callback, qos, raw=False, admit=None, lazy=False,
                   polled=False):
        if self._bag is not None:
            return self._bag.subscribe(self, msg_type, topic, callback, qos, raw=raw,
                                       admit=admit, lazy=lazy, polled=polled)
        if admit is not None:
            def receive(data, passed_on=callback):
                if admit():
                    passed_on(data)
            callback = receive
        if raw:
            return self.create_loop_input(msg_type, topic, callback, qos, polled, arrival=False)
        return self.create_subscription(msg_type, topic, callback, qos)

    @property
    def arrivals(self):
        """Loop messages kept so far (a flood beyond the cap is dropped, not kept)."""
        return self._arrivals

    @property
    def result(self):
        """The EpisodeResult once the episode is recorded, else None."""
        return self._result

    def _configure(self, config, changed):
        self._config = config
        if self._log is None:
            common = config.common
            log = RealtimeLog if config.mode == REALTIME else EpisodeLog
            self._log = log(common.building.n_stories, common.building.n_actuators,
                            common.period_ns,
                            topics.CHANNEL_TOPICS)


def main(args=None):
    """Run the recorder node."""
    spin_node(RecorderNode, args)


if __name__ == '__main__':
    main()
