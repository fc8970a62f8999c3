"""The recorder's end of an episode: when it is recorded, its summary, its files.

The node (:mod:`.node`) records until the plant's ``episode_end`` has
arrived together with all the samples it announces; then it publishes the
peaks summary on ``peaks`` and, with ``output_dir``, writes ``summary.json``
and ``histories.csv`` (see :mod:`.files`) and closes the bag.  An episode
whose loop falls silent without an ``episode_end`` ends after
``silence_timeout``; a node stopped before the end writes what it has as
incomplete.  An std_msgs/Empty on ``peaks_request`` asks for the summary of
what has been recorded so far.

Real-time mode (``mode: realtime``): once ``episode_end`` is in, it waits up
to :data:`FINISH_GRACE` for the command answering the last sample, and for
the plant's arrival latencies it announces.  In either mode it also waits, up to
``finish_timeout``, for the final /diagnostics status of the controller and the delay node
it has heard from (their drop counts at the episode's end, for the summary; see
:class:`~..common.diagnostics.PeerDrops`).

An ``episode_end`` no plant can have sent is dropped and counted (under ``episode_end`` in the
recorder's drops, so in the summary and on /diagnostics), and the recording goes on as if it
had not come: one that cannot be read (``'undecodable'``), one whose counts are out of their
bounds (``'implausible'``, see :mod:`.plant_end`), and, when the episode is recorded at its
finish timeout, one whose ``samples`` lie more than :data:`.channels.GAP_WINDOW` beyond the
latest sample received on the plant's topics (``'implausible'``: a plant's lost tail is shorter,
as a gap of the recording is), so that its count never sizes what the recorder allocates.
"""

from dataclasses import replace
import json
import time

from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from .bag import BagError
from .channels import GAP_WINDOW
from .files import BAG_DIR, write_files
from .plant_end import ImplausibleEnd, read_episode_end, read_latencies, with_latencies
from ..common.params import REALTIME
from ..transport import topics
from ...peaks_text import peak_table

MAX_ARRIVALS = 10_000_000
"""Most arrival latencies kept (a bound on the memory a flood of them may take)."""

FINISH_GRACE = 0.5
"""Real-time mode: longest wait [s, wall clock] for the last command after episode_end."""


class EpisodeEnding:
    """The recorder node's end of an episode (a mixin)."""

    def cleanup_loop(self):
        """Close the recording as :meth:`shutdown_loop` does; a configure starts a new one."""
        self.shutdown_loop()
        self._bag = None
        self._result = None
        self._arrivals = 0

    def shutdown_loop(self):
        """Record what arrived of an unfinished episode, close the bag.

        A node stopped after messages arrived and before the episode was
        recorded writes the files as incomplete and sets :attr:`exit_status` to 1;
        one that received nothing removes its (empty) bag: it leaves no files.
        """
        if self._result is None and self._arrivals:
            self.exit_status = 1
            self._read_received()
            if self._end is not None:
                self._within_reach()
            self._finish(self._end or {'samples': self._log.reached(), 'reason': 'interrupted'},
                         'the recorder was stopped before the episode ended', publish=False)
        elif self._bag is not None and not self._bag.closed:
            self._bag.discard()

    def _close_bag(self):
        """Close the bag where it is, logging the outcome (an error sets exit_status 1)."""
        try:
            paths = self._bag.close()
        except BagError as error:
            self.exit_status = 1
            self.get_logger().error(str(error))
        else:
            self.get_logger().info(f"wrote {', '.join(str(p) for p in paths)}")

    def _on_end(self, msg):
        topic = topics.EPISODE_END
        try:
            end, plant_end, realtime = read_episode_end(msg.data, MAX_ARRIVALS)
        except ImplausibleEnd as error:
            self.guard.drop(topic, 'implausible', f'{topic}: {error}')
            return
        except ValueError as error:
            self.guard.drop(topic, 'undecodable', f'{topic}: {error}')
            return
        if self._result is not None or self._end is not None:
            return
        self.take_polled()   # the samples the plant announces may wait in the polled inputs
        self._plant_end = plant_end
        wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        if self._config.mode == REALTIME:
            end['realtime'] = realtime
            self._grace = self.create_timer(FINISH_GRACE, self._on_grace, clock=wall)
        self._end = end
        self._finish_timer = self.create_timer(
            self._config.finish_timeout, self._on_finish_timeout, clock=wall)
        self._try_finish()

    def _on_latencies(self, msg):
        try:
            first, latencies = read_latencies(msg.data)
        except ValueError as error:
            self.get_logger().error(f'arrival_latencies: {error}')
            return
        # Bounded per sample, as a loop topic: the plant's arrivals are about one per sample.
        last = min(first + len(latencies), MAX_ARRIVALS, self._flood_cap())
        if 0 <= first < last:
            self._latencies.update(zip(range(first, last), latencies))
        self._try_finish()

    def _on_grace(self):
        self._grace.cancel()
        self._graced = True
        self.take_polled()
        self._try_finish()

    def _on_finish_timeout(self):
        self._finish_timer.cancel()
        self.take_polled()
        self._try_finish(final=True)

    def _on_silence_check(self):
        """End an episode whose loop fell silent without an episode_end."""
        if self._result is not None or self._end is not None or not self._arrivals:
            return
        now = time.monotonic()
        if self._arrivals != self._arrivals_seen:
            self._arrivals_seen, self._last_arrival = self._arrivals, now
            return
        silent = now - self._last_arrival
        if silent < self._config.silence_timeout:
            return
        self._read_received()
        self._finish({'samples': self._log.reached(), 'reason': 'recorder_timeout'},
                     f'no episode_end: no loop message for {silent:.3g} s')

    def _try_finish(self, final=False):
        """Record the episode once its samples are in, or with gaps when ``final``."""
        if self._result is not None or self._end is None:
            return
        samples = self._end['samples']
        # Lockstep: every channel has a message per sample (a cheap count before reading).
        if (not final and self._config.mode != REALTIME
                and not self._all_received(samples)):
            return
        self._read_received()
        if final and not self._within_reach():
            return
        if not final and self._log.count() < samples:
            return
        if not final and self._config.mode == REALTIME and (
                (not self._graced and not self._log.commanded(samples - 1))
                or len(self._latencies) < (self._end['realtime'] or {}).get('arrivals', 0)):
            return
        waiting = self._peer_drops.waiting()
        if waiting and not final:
            return   # the final drop counts of a peer (PeerDrops)
        if waiting:
            self.get_logger().warning(
                f"no final /diagnostics status from {' and '.join(waiting)} within "
                f'finish_timeout: its drops in the summary are those of its last status')
        self._finish(self._end)

    def _within_reach(self):
        """Return True if the episode_end in hand is within reach of the samples received.

        Else drop it (counted), and record on as before it came.
        """
        end = self._end
        realtime = end.get('realtime')
        start = (realtime or {}).get('start_ns') if self._config.mode == REALTIME else 0
        reach = self._log.reach(start)
        if end['samples'] <= reach + GAP_WINDOW:
            return True
        topic = topics.EPISODE_END
        self.guard.drop(topic, 'implausible', (
            f"{topic}: samples: {end['samples']} claimed, more than {GAP_WINDOW} beyond the "
            f"{reach} received on the plant's topics"))
        for timer in (self._finish_timer, self._grace):
            if timer is not None:
                self.destroy_timer(timer)
        self._end, self._plant_end = None, {}
        self._finish_timer = self._grace = None
        self._graced = False
        return False

    def _finish(self, end, missing=None, publish=True):
        """Record the episode ``end`` describes, publish its summary and write its files.

        ``missing`` says why the episode is incomplete beyond its gaps (no
        episode_end, the node stopped); ``publish`` False when the node is stopping.
        """
        end = with_latencies(end, self._latencies, self._flood_cap())
        result = self._with_delays(self._log.result(**end))
        result = replace(result, **self._faults())
        if missing is not None:
            result = replace(result, complete=False, incomplete='; '.join(
                filter(None, (missing, result.incomplete))))
        if self._config.output_dir:
            result = self._write(result)
        self._result = result
        summary = result.summary()
        if publish:
            self._publish(summary)
        failed = not result.stable or result.reason != 'completed' or not result.complete
        log = self.get_logger().error if failed else self.get_logger().info
        log(f'episode {result.reason}: {result.samples} samples, peak drift '
            f"{max(summary['drift_m'], default=0.0):.4g} m, peak accel "
            f"{max(summary['accel_m_s2'], default=0.0):.4g} m/s^2, peak force commanded "
            f"{summary['commanded_force_N']:.4g} N, applied {summary['applied_force_N']:.4g} N"
            + ('' if result.stable else ', UNSTABLE (diverged)')
            + ''.join(f', {count} {key}' for key, count in result.clipped.items() if count)
            + (f', dropped {result.dropped}' if result.dropped else '')
            + ('' if result.complete else f', INCOMPLETE: {result.incomplete}')
            + '\n' + peak_table(result.peaks(), summary['applied_force_N']))
        self.done.set_result(result)

    def _write(self, result):
        """Write the files of ``result``; return it with what was written and what not."""
        output_dir, bag = self._config.output_dir, self._bag
        unwritten = dict(self._no_bag)
        if output_dir != self._prepared:  # output_dir changed during the episode
            if bag is not None:  # the bag stays where it was opened
                unwritten[BAG_DIR] = f'in {bag.directory}, output_dir changed since'
                self._close_bag()
                bag = None
            try:
                self._prepare(output_dir)
            except ValueError as error:
                self.exit_status = 1
                self.get_logger().error(f'no files written: {error}')
                return replace(result, complete=False, unwritten={'output_dir': str(error)},
                               incomplete='; '.join(filter(None, (
                                   result.incomplete, f'no files written: {error}'))))
        result, paths = write_files(output_dir, result, bag, unwritten)
        if paths:
            self.get_logger().info(f"wrote {', '.join(str(p) for p in paths)}")
        if result.unwritten:
            self.exit_status = 1
            self.get_logger().error(
                f'output_dir {output_dir!r}: not written: ' + '; '.join(
                    f'{name} ({reason})' for name, reason in result.unwritten.items())
                + f"; written whole: {', '.join(result.files) or 'nothing'}")
        return result

    def _on_request(self, msg):
        """Answer a peaks_request; a flood of them costs a summary per 1/8 more samples.

        The summary of the samples so far is made again once they have grown by an eighth
        (at least one sample) since the last one made, else the last is published again:
        the work stays bounded per sample, and an answer is at most an eighth behind.
        """
        if self._result is not None:
            if self._answer is None or self._answer[0] is not None:
                self._answer = (None, json.dumps(self._result.summary()))
        else:
            self.take_polled()
            self._read_received()
            count = self._log.count()
            if self._answer is None or count >= self._answer[0] + max(1, self._answer[0] // 8):
                result = replace(self._log.result(reason='running'), **self._faults())
                self._answer = (count, json.dumps({**result.summary(), 'complete': False}))
        self._peaks_pub.publish(String(data=self._answer[1]))

    def _faults(self):
        """Return the drops of the loop's nodes, the plant's error, force bounds, clip counts."""
        dropped = {'plant': self._plant_end.get('dropped'), **self._peer_drops.dropped,
                   'recorder': self.guard.dropped}
        return {'dropped': {node: counts for node, counts in dropped.items() if counts},
                'error': self._plant_end.get('error'),
                'force_limit': self._plant_end.get('force_limit', 0.0),
                'max_force': self._plant_end.get('max_force', float('inf')),
                'clipped': self._plant_end.get('clipped', {})}

    def _publish(self, summary):
        self._peaks_pub.publish(String(data=json.dumps(summary)))
