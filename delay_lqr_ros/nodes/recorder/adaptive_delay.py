"""The recorder's ``adaptive_delay`` topic: the adaptive controller's estimate of each sample.

The recorder subscribes to it whatever the controller's mode (a fixed design publishes
nothing there, and the episode then has no delay history); it is not one of the loop's
channels: the episode neither waits for it nor counts its gaps.  Its messages go into the
bag as they arrive (the topic is added to the bag with its first message: a fixed design's
bag has no trace of it), and at the end of the episode they make the result's ``delays``
(:func:`delay_lqr_ros.core.delay_history.delay_history`: ``histories.csv``'s delay columns
and the summary's ``adaptive`` entry).  At most as many are kept as a loop topic
(:meth:`.channels.LoopChannels._flood_cap`); one beyond, or one the recorder cannot read, is
dropped and counted.
"""

from dataclasses import replace

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from ..transport import topics
from ..transport.messages import MessageError, read_adaptive_delay
from ...core.delay_history import delay_history


class AdaptiveDelayChannel:
    """The recorder node's ``adaptive_delay`` subscription and its history (a mixin)."""

    def _subscribe_adaptive_delay(self, polled):
        """Subscribe to ``adaptive_delay`` (after the readiness: no publisher is needed).

        ``polled`` as the loop topics (real time: see :mod:`..common.polled`).
        """
        self._adaptive_delays = []
        self._subs.append(self._subscribe(
            JointState, topics.ADAPTIVE_DELAY, self._adaptive_delays.append, topics.LOOP_QOS,
            raw=True, admit=self._admit_adaptive_delay, lazy=True, polled=polled))

    def _admit_adaptive_delay(self):
        if not self._active or len(self._adaptive_delays) >= self._flood_cap():
            self.guard.drop(topics.ADAPTIVE_DELAY, 'inactive' if not self._active else 'flood',
                            f'{topics.ADAPTIVE_DELAY}: not kept')
            return False
        return True

    def _with_delays(self, result):
        """Return ``result`` with the delay history of the messages received (if any)."""
        stamps, values = [], []
        for data in self._adaptive_delays:
            try:
                sample = read_adaptive_delay(deserialize_message(data, JointState))
            except (MessageError, RuntimeError) as error:  # wrong size, names or bytes
                self.guard.drop(topics.ADAPTIVE_DELAY, getattr(error, 'reason', 'decode'),
                                f'{topics.ADAPTIVE_DELAY}: {error}')
                continue
            stamps.append(sample[0])
            values.append(sample[1])
        if not stamps:
            return result
        start = (result.realtime or {}).get('start_ns', 0)
        return replace(result, delays=delay_history(
            result.samples, self._config.common.period_ns, (np.array(stamps), np.array(values)),
            self._log.received('command'), self._log.received('applied'), start))
