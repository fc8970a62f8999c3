"""The plant's real-time stepper (``mode: realtime``): a wall-clock timer at 1/T.

Sample k is stamped start + kT in ROS time (the system clock; /clock is not
published).  Each force acts from the instant it arrives (see
:class:`delay_lqr_ros.core.realtime_schedule.ForceTimeline`), unless it arrives more
than ``stale_tolerance`` after its release stamp: it is then dropped as ``'late'``,
never applied.  Once the end of
sample k has passed, the plant integrates it exactly with those segments and publishes sample k + 1
(several samples after a missed tick).  When no force has arrived for
``watchdog_timeout`` it applies ``watchdog_action`` (zero force, or hold the
last one) until a force arrives again, and so when no force at all has arrived
``first_force_timeout`` after sample 0 (a controller that never commands); if
none has arrived ``peer_timeout`` later still, the episode ends with reason
``peer_timeout`` and a one-line ``error``; while the watchdog acts the plant's
/diagnostics say so at ERROR; it looks at the samples the plant
publishes on time, not at those it catches up after a missed tick (their
forces may still wait in its own queue).  ``episode_end`` then carries a
``realtime`` report of bounded size: the start, tick jitter, late samples,
missed ticks, the spread of the release-to-arrival latency, the number of
``arrivals`` and the watchdog's first :data:`LISTED_GAPS` gaps.  The latency of
each arrival goes out on ``arrival_latencies`` (std_msgs/String, JSON
``{"first": i, "latencies_ns": [...]}``), :data:`ARRIVALS_EVERY` arrivals a
message and the rest before ``episode_end``.

Before sample 0 the plant checks the rate (:mod:`.rate_check`): a few hundred ticks of its
timer, each doing a sample's integration, then one line, a warning naming the period that is
safe when the machine falls behind (``rate_check`` in the report).  During the episode, more
than ``max_late_fraction`` of its ticks behind (a tick that found more than one sample
due: it came after a missed one; ``behind_ticks`` of ``ticks`` in the report), or of its
samples completed late by such ticks (``missed_ticks`` of ``samples``), ends it with reason
``overrun``: a loop that falls behind again and again, or stalls for much of the episode, not
one short stall it caught up.
"""

import json
import time

import numpy as np

from std_msgs.msg import String

from ..transport import topics
from ..common.cpu_steal import cpu_times, steal_fraction
from ..common.diagnostics import ERROR
from ..common.executor import timer_callback
from ..common.faults import realtime_window
from ..common.wall_clock import now_ns, wall_clock
from .stepper import Stepper
from ...core.discretization import seconds_to_ns
from ...core.realtime_schedule import ForceTimeline, RESOLUTION_NS
from ...core.simulation import saturate
from ...core.timing import period_timing, spread
from .rate_check import check_ticks, overrun, rate_verdict, verdict_text

FUTURE_TOLERANCE_NS = 1_000_000
"""A force that arrives more than this before its release stamp is reported
(the delay node's clock is ahead of the plant's, or it runs in lockstep mode)."""

ARRIVALS_EVERY = 256
"""Arrival latencies published in one ``arrival_latencies`` message."""

LISTED_GAPS = 20
"""Most watchdog gaps listed in ``episode_end`` (``events`` counts them all)."""


class RealtimeStepper(Stepper):
    """Steps the plant on the wall clock, with the forces that have arrived."""

    def __init__(self, node, config, outputs, end):
        super().__init__(node, config, outputs, end)
        # Every segment a real-time sample can have, computed now rather than mid-tick.
        period = self._period_ns
        for duration in range(0, period + 1, RESOLUTION_NS):
            self._integrator.segment(duration)
            self._integrator.segment(period - duration)
        self._wall = wall_clock()
        self._stale_ns = seconds_to_ns(config.stale_tolerance)
        self._timeline = None
        self._tick_timer = None
        self._running = False
        self._published = []
        self._missed = 0
        self._tripped = False
        self._sent = 0
        self._ticks = 0
        self._behind = 0
        self._check = None
        self._check_timer = None
        self._rate_check = None

    def configure(self, config):
        """Take a changed configuration (``force_limit``, the watchdog, ``stale_tolerance``)."""
        super().configure(config)
        self._stale_ns = seconds_to_ns(config.stale_tolerance)
        if self._timeline is not None:
            self._timeline.configure_watchdog(
                seconds_to_ns(config.watchdog_timeout), config.watchdog_action)

    def health(self):
        """Return the watchdog state and the missed ticks (the plant's /diagnostics)."""
        timeline = self._timeline
        return {'watchdog': 'tripped' if timeline is not None and timeline.tripped else 'ok',
                'missed_ticks': self._missed}

    def problems(self):
        """Return a tripped watchdog as an ERROR of the plant's /diagnostics."""
        timeline = self._timeline
        if timeline is None or not timeline.tripped:
            return []
        return [(ERROR, self._silence(timeline.tripped_for(self.k)))]

    def _silence(self, samples):
        """Return in words that the watchdog has acted for ``samples`` samples."""
        config = self._config
        why = ('no applied_force ever arrived' if self._timeline.never_arrived
               else f'no applied_force for {config.watchdog_timeout:g} s and more')
        return (f'watchdog tripped: {why}; {config.watchdog_action} force for '
                f'{samples * config.common.sample_period:.3g} s (controller or delay node '
                'stopped?)')

    def start(self):
        """Check the rate (:mod:`.rate_check`), then start the episode."""
        self._running = True
        self._check = ([], [], check_ticks(self._period_ns), cpu_times())
        self._check_timer = self._node.create_timer(
            self._config.common.sample_period, timer_callback(self._check_tick),
            clock=self._wall)

    def _check_tick(self):
        """Time one tick of the rate check and the work of a sample (nothing published)."""
        ticks, work, wanted, cpu_before = self._check
        ticks.append(now_ns())
        self._node.take_polled()
        begin = time.perf_counter_ns()
        zero = np.zeros(self._config.common.building.n_actuators)
        self._state_wire.encode(0, self._integrator.step(
            self._z, self._ground[0], self._ground[1], self._clip([(self._period_ns, zero)])))
        work.append(time.perf_counter_ns() - begin)
        if len(ticks) < wanted or not self._running:
            return
        self._stop_check()
        period = self._config.common.sample_period
        self._rate_check = verdict = rate_verdict(
            ticks, work, self._period_ns, steal_fraction(cpu_before, cpu_times()))
        logger = self._node.get_logger()
        (logger.info if verdict['ok'] else logger.warning)(verdict_text(verdict, period))
        self._begin()

    def _stop_check(self):
        if self._check_timer is not None:
            self._check_timer.cancel()
            self._node.destroy_timer(self._check_timer)
            self._check_timer = None

    def _begin(self):
        """Publish sample 0 now, then complete one sample per tick of the wall clock."""
        config = self._config
        start = now_ns()
        self._timeline = ForceTimeline(
            config.common.building.n_actuators, self._period_ns, start,
            seconds_to_ns(config.watchdog_timeout), config.watchdog_action,
            seconds_to_ns(config.first_force_timeout))
        self._publish_sample(start)
        self._tick_timer = self._node.create_timer(
            config.common.sample_period, timer_callback(self._tick), clock=self._wall)

    def take(self, msg, arrived_ns=None):
        """Take a force: it acts from its arrival on (``arrived_ns``, else now)."""
        now = now_ns() if arrived_ns is None else arrived_ns
        topic = topics.APPLIED_FORCE
        guard = self._outputs.guard
        if self._timeline is None:
            guard.drop(topic, 'outside_episode', f'{topic}: the rate check runs, no sample yet')
            return
        force = guard.read(topic, self._read_force, msg, order=None,
                           window=realtime_window(now, self._period_ns),
                           late=(now - self._stale_ns, 'stale_tolerance'))
        if force is None:
            return
        stamp, force = force
        logger = self._node.get_logger()
        arrived = self._timeline.arrive(now, stamp, self._capped(force))
        if len(self._timeline.latencies_ns) - self._sent >= ARRIVALS_EVERY:
            self._send_arrivals()
        if not arrived:
            guard.drop(topic, 'stale', f'{topic}: released at {stamp} ns, before the '
                                       'previous one')
        elif stamp - now > FUTURE_TOLERANCE_NS:
            logger.warning(
                f'applied_force arrived {(stamp - now) / 1e9:.6f} s before its release stamp: '
                "is the delay node's clock ahead, or the delay node in mode 'lockstep'?",
                throttle_duration_sec=1.0)

    def finish(self):
        """Stop the ticks; return the ``realtime`` report (none if it never started)."""
        self._running = False
        self._stop_check()
        if self._timeline is None:
            return {}
        self._tick_timer.cancel()
        self._send_arrivals()
        return {'realtime': self._report()}

    def _send_arrivals(self):
        """Publish the arrival latencies not sent yet."""
        latencies = self._timeline.latencies_ns
        if len(latencies) > self._sent:
            self._outputs.arrivals.publish(String(data=json.dumps(
                {'first': self._sent, 'latencies_ns': latencies[self._sent:]})))
            self._sent = len(latencies)

    def _publish_sample(self, now):
        """Publish sample k; the watchdog looks only when the plant is on time."""
        k = self.k
        timeline = self._timeline
        time_ns = timeline.sample_start(k)
        on_time = timeline.sample_start(k + 1) > now
        acting = saturate(timeline.begin(k, on_time), self._config.force_limit)
        self._report_watchdog(k)
        self._published.append(now)
        self._publish_state(self._state_wire.encode(time_ns, self._z))
        self._publish_ground(self._ground_wire.encode(time_ns, (self._ground[k],)))
        self._publish_accel(self._accel_wire.encode(
            time_ns, self._ca.dot(self._z) + self._da.dot(acting)))
        self._publish_sensors(time_ns, acting)

    def _tick(self):
        """Complete every sample whose end has passed (more than one after a missed tick)."""
        self._node.take_polled()
        now = now_ns()
        completed = 0
        timeline = self._timeline
        limit = self._config.max_late_fraction
        while self._running and timeline.sample_start(self.k + 1) <= now:
            if completed:
                self._missed += 1
                # A long stall is judged as it is caught up, before it ends the episode.
                if overrun(self._behind + 1, self._ticks + 1, self._missed, self.k, limit):
                    self._ticks, self._behind = self._ticks + 1, self._behind + 1
                    return self._overrun(limit)
            completed += 1
            k = self.k
            segments = timeline.segments(k)
            self._report_watchdog(k)
            self._z = self._integrator.step(
                self._z, self._ground[k], self._ground[k + 1], self._clip(segments)).tolist()
            if self._next_sample():
                self._publish_sample(now)
        self._ticks += completed > 0
        self._behind += completed > 1
        if self._running and overrun(self._behind, self._ticks, self._missed, self.k, limit):
            return self._overrun(limit)
        # A loop that never commanded ends; one that stopped waits (a restarted controller
        # needs seconds to join: see docs/realtime.md, "Bumpless restart").
        silent = timeline.tripped_for(self.k) * self._config.common.sample_period
        if (self._running and timeline.never_arrived and self._config.peer_timeout
                and silent >= self._config.peer_timeout):
            self._end('peer_timeout', self._silence(timeline.tripped_for(self.k))
                      + f', peer_timeout = {self._config.peer_timeout:g} s')

    def _overrun(self, limit):
        """End the episode with reason 'overrun', logging why."""
        check = self._rate_check
        found = (f" (the rate check before it found {1000 * check['safe_period_s']:g} ms safe "
                 'for the plant alone)' if check else '')
        self._node.get_logger().error(
            f'overrun: {self._behind} of {self._ticks} ticks behind and {self._missed} of '
            f'{self.k} samples late (after a missed tick), more of either than '
            f'max_late_fraction = {limit:g}: this machine does not keep '
            f'T = {self._config.common.sample_period:g} s{found}')
        self._end('overrun')

    def _report_watchdog(self, k):
        """Log the watchdog's safe force starting or ending in sample k."""
        tripped = self._timeline.tripped
        if tripped == self._tripped:
            return
        self._tripped = tripped
        config = self._config
        if tripped:
            self._node.get_logger().warning(
                f'watchdog: no force for {config.watchdog_timeout:g} s' + (
                    f' (none ever, {config.first_force_timeout:g} s after the start)'
                    if self._timeline.never_arrived else '')
                + f': {config.watchdog_action} force from sample {k} on')
        else:
            first = self._timeline.gaps[-1][0]
            self._node.get_logger().info(
                f'watchdog: a force arrived again in sample {k}, after '
                f'{k - first} samples of {config.watchdog_action} force')

    def _report(self):
        """Return the timing and watchdog report of the episode (JSON-ready)."""
        timeline, config = self._timeline, self._config
        return {
            'start_ns': timeline.sample_start(0),
            **period_timing(self._published, self._period_ns),
            'missed_ticks': self._missed,
            'ticks': self._ticks,
            'behind_ticks': self._behind,
            'max_late_fraction': config.max_late_fraction,
            'rate_check': self._rate_check,
            'release_to_arrival_s': spread(timeline.latencies_ns),
            'arrivals': len(timeline.latencies_ns),
            'stale_forces': timeline.stale,
            'watchdog': {'action': config.watchdog_action,
                         'timeout_s': config.watchdog_timeout,
                         'first_force_timeout_s': config.first_force_timeout,
                         'never_arrived': timeline.never_arrived,
                         'events': len(timeline.gaps), 'gaps': timeline.gaps[:LISTED_GAPS]},
        }
