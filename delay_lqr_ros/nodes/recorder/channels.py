"""The recorder's loop topics: their stamp windows, kept serialized, read in batches.

It takes the loop topics serialized, keeps the bytes, and reads them (see
:mod:`..transport.wire`) :data:`READ_EVERY` messages of a topic at a time,
and when the episode end is in or a summary is requested: a message it
cannot use is dropped and counted then (see :mod:`..common.faults`).

Its work is bounded per sample whatever arrives: a topic keeps at most
:data:`FLOOD_FACTOR` messages per sample of the plant received (the fewest of
its three topics), plus :data:`FLOOD_HEADROOM`; a message beyond is dropped
on arrival, before the bag, and counted as ``'flood'``.
"""

from ..common.faults import MONOTONIC, STRICT
from ..transport import topics
from ..transport import wire
from ..transport.messages import read_floor_acceleration, read_force, read_ground, read_state
from ...core.episode_log import CHANNELS, PLANT_CHANNELS
from ...core.setup_check import MAX_DELAY_PERIODS

GAP_WINDOW = 50
"""Periods a sampled topic's stamp may jump ahead of the last one and still be taken (a run
of up to GAP_WINDOW - 1 lost samples is recorded as a gap; a stamp further ahead is out of
window, as one off by an hour is)."""

FLOOD_FACTOR = 4
"""Most messages a loop topic keeps per sample of the plant received (a loop topic has one)."""

FLOOD_HEADROOM = 1024
"""Messages per loop topic kept beyond FLOOD_FACTOR per sample (a topic that starts first)."""

READ_EVERY = 1024
"""Messages of a channel kept serialized until they are read together: reading many at once is
cheap per message, and the values take a sixth of the memory of the bytes."""


class LoopChannels:
    """The recorder node's loop topics, kept serialized and read in batches (a mixin)."""

    def _open_channels(self, n_stories, n_actuators, period_ns):
        """Set up the reading of the loop topics; return (topic, channel, layout, read) of each.

        ``n`` stories, ``r`` actuators, a sample period of ``period_ns``.
        """
        inputs = (
            (topics.STATE, 'state', wire.state_format(n_stories),
             lambda m: read_state(m, n_stories)),
            (topics.FLOOR_ACCELERATION, 'accel', wire.floor_acceleration_format(n_stories),
             lambda m: read_floor_acceleration(m, n_stories)),
            (topics.GROUND_ACCELERATION, 'ground', wire.ground_format(), read_ground),
            (topics.ACTUATOR_COMMAND, 'command', wire.force_format(n_actuators),
             lambda m: read_force(m, n_actuators, topics.ACTUATOR_COMMAND)),
            (topics.APPLIED_FORCE, 'applied', wire.force_format(n_actuators),
             lambda m: read_force(m, n_actuators)),
        )
        # Stamp windows (see ..faults): a sampled topic within GAP_WINDOW periods of its last
        # stamp (samples the middleware lost are gaps of the recording, not a reason to drop
        # the next one); the applied forces within the longest delay (a delay set longer moves
        # them ahead).
        self._inputs = {
            channel: (topic, layout, layout.reader(read),
                      *((MONOTONIC, (MAX_DELAY_PERIODS + 1) * period_ns)
                        if topic == topics.APPLIED_FORCE else (STRICT, GAP_WINDOW * period_ns)))
            for topic, channel, layout, read in inputs}
        self._received = {channel: [] for channel in CHANNELS}
        """Messages of each channel received and not read yet (serialized)."""
        self._read = dict.fromkeys(CHANNELS, 0)
        self._cap = FLOOD_HEADROOM
        """The flood cap last computed: the cap only grows, so a count below it is admitted
        without computing it again."""
        return inputs

    def _admitter(self, channel):
        """Return the check of a channel's message on arrival: False drops it (and counts it)."""
        topic = self._inputs[channel][0]
        received, read = self._received, self._read

        def admit():
            if not self._active:
                self.guard.drop(topic, 'inactive', f'{topic}: the recorder is inactive')
                return False
            count = read[channel] + len(received[channel])
            if count >= self._cap:
                self._cap = self._flood_cap()
                if count >= self._cap:
                    self.guard.drop(topic, 'flood', f'{topic}: more than {FLOOD_FACTOR} '
                                    f'messages per sample of the plant (cap {self._cap})')
                    return False
            return True
        return admit

    def _flood_cap(self):
        """Return the most messages a loop topic keeps now (FLOOD_FACTOR per plant sample)."""
        received, read = self._received, self._read
        plant = min(read[c] + len(received[c]) for c in PLANT_CHANNELS)
        return FLOOD_FACTOR * plant + FLOOD_HEADROOM

    def _receiver(self, channel):
        """Return the callback of a channel's admitted messages (see :meth:`_admitter`)."""
        received = self._received[channel]
        keep = received.append

        def receive(data):
            self._arrivals += 1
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
        stamps, values = self.guard.read_many(topic, layout, reader, received, order, step)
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
