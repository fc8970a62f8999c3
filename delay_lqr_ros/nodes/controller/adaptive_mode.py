"""The controller's adaptive mode: the actual delay estimated online, the gain re-designed for it.

With ``adaptive: true`` (see :mod:`.adaptive_params`) the controller runs the core's
:class:`~delay_lqr_ros.core.adaptive.AdaptiveLaw` (docs/adaptive.md): its command history
holds ``max_design_delay`` from the start, and the law switches design at a sample boundary.
What the estimator needs of each sample k, the controller collects by stamp: the command U(k)
it issued, the ground acceleration and the floor accelerations stamped kT it subscribes to,
and (``adaptive_load_cell``) the force acting at kT, the last ``applied_force`` stamped at or
before kT.  Once a sample is complete it goes to :class:`.estimator_worker.EstimatorWorker`,
a process of its own, which also makes every re-design (the predictor form); so no sample
waits for either in real time.

The estimator's window is a run of consecutive samples, so a sample that never completes is
not skipped but told: with the next one sent go the samples since the last, each with what
is known of it (:meth:`.DelayEstimator.update` predicts through a sample without its
accelerations and leaves its rows out).  The command of a sample the controller lost
(:mod:`.lost_samples`) is the force the actuator held; one the worker was too far behind for
(``MAX_BEHIND``) goes without its accelerations; where no command is known (a run of lost
samples beyond ``max_lost_time``, more than ``KEEP_SAMPLES`` of them, the forces in flight
when a restarted controller joins a running episode) the estimator waits until the unknown
commands have left its window.

At each state the controller takes the worker's answers in, hands each sample's estimate to
the law's policy (threshold, hysteresis, dwell), sends the worker the delay the policy asks a
design for, offers the law a design that came back (or reports one that failed), and then
lets the law switch.  Each sample's estimate goes out on ``adaptive_delay`` (stamped kT:
the estimate and confidence after the sample, and the delay of the design that issued its
command; :func:`..transport.messages.adaptive_delay_message`), which the recorder keeps.
On sim time (``use_sim_time``: lockstep, where episode time stands still
while the controller waits) it first waits for every answer outstanding, so the switch comes
at the sample :func:`core.adaptive_simulation.simulate_delay_profile` switches at; on the
system clock it takes what is in and never waits.

Faults: an estimate outside [0, max_design_delay], a design that fails, or a worker that
stops answering keeps the last design and makes /diagnostics WARN with the reason.  A
controller restarted mid-episode starts from its configured ``design_delay`` and tracks from
there.  A change of ``q``, ``r``, ``design_delay``, ``gain_method`` or ``enabled`` is refused
in adaptive mode (the law re-designs by itself; ``ros2 lifecycle set /controller deactivate``
holds zero force).
"""

import bisect
import collections

import numpy as np
from sensor_msgs.msg import Imu, JointState

from .design_switch import DesignSwitching
from .estimator_worker import DESIGN, EstimatorWorker, SAMPLE
from .params import DESIGN_PARAMETERS
from ..common.faults import MONOTONIC, STRICT
from ..common.specs import ParameterError
from ..transport import topics
from ..transport.messages import (adaptive_delay_message, read_floor_acceleration,
                                  read_force, read_ground)
from ..transport.wire import floor_acceleration_format, force_format, ground_format
from ...core.adaptive import AdaptiveLaw
from ...core.controller import DelayCompensatedLaw

WAIT_TIMEOUT = 30.0
"""Longest wait [s, wall clock] on sim time for one answer of the worker (its start-up, the
imports of numpy and scipy, included); beyond it the worker is given up (WARN)."""
REFUSAL_LOG_PERIOD = 5.0
"""Least wall time [s] between two log lines of refused re-designs (each is counted)."""
KEEP_SAMPLES = 64
"""Samples kept while they wait for their other measurements, and most samples told to the
estimator in one gap (the older ones of a longer gap go as one command not known)."""
MAX_BEHIND = 64
"""Most requests the worker may have outstanding on the system clock: a sample beyond them
is left out (counted in ``adaptive.samples_left_out``), so that the pipe never fills and a
send never blocks the loop; it goes with the next one sent, without its accelerations."""
UNKNOWN = (None, None, None, None)
"""A sample of a gap of which nothing is known: (command, accel, ground, force)."""


class AdaptiveMode(DesignSwitching):
    """The controller node's adaptive mode (a mixin; inactive with ``adaptive: false``)."""

    _adaptive = None
    _worker = None

    def _control_law(self, config):
        """Return the control law of the first configuration: fixed, or the adaptive law's."""
        n_states, n_actuators = 2 * config.common.building.n_stories, \
            config.common.building.n_actuators
        if config.adaptive is None:
            return DelayCompensatedLaw(self._law_design(config), n_states, n_actuators,
                                       config.max_l, config.max_force)
        common = config.common
        self._adaptive = AdaptiveLaw(config.design, n_states, n_actuators, None,
                                     config.adaptive.settings, common.sample_period,
                                     max_force=config.max_force)
        self._worker = EstimatorWorker(common.building, common.sample_period, config.Q,
                                       config.R, config.adaptive.estimator)
        self._samples = {}
        self._sent = -1
        self._designed = collections.deque()  # (k, stamp, design delay) of each sample sent
        self._left_out = 0
        self._forces = []
        self._gap = collections.deque(maxlen=KEEP_SAMPLES)  # samples since the last one sent
        self._gap_lost = False   # True if older samples of the gap were let go
        self._joined = None   # True if the first state was not at rest
        self._first = None    # stamp // T of the first state: the law's sample 0
        self._asked = None
        self._estimator_error = ''
        self._load_cell = config.adaptive.load_cell
        self._wait = WAIT_TIMEOUT if self.get_parameter('use_sim_time').value else 0.0
        self.get_logger().info(
            f'adaptive: estimating the delay in [0, {config.adaptive.estimator["max_delay"]:g}]'
            f' s, designs up to max_design_delay {config.adaptive.settings.max_design_delay:g} '
            's, re-designed by the predictor form in a process of its own')
        return self._adaptive.law

    def subscribe_adaptive(self):
        """Subscribe to what the estimator needs (adaptive mode only)."""
        if self._adaptive is None:
            return
        self._delay_pub = self.guarded_publisher(JointState, topics.ADAPTIVE_DELAY,
                                                 topics.LOOP_QOS)
        n_stories, n_actuators = self._n_stories, self._n_actuators
        readers = [
            (topics.GROUND_ACCELERATION, Imu, ground_format().reader(
                lambda msg: _as_tuple(read_ground(msg))), 'ground'),
            (topics.FLOOR_ACCELERATION, JointState, floor_acceleration_format(n_stories).reader(
                lambda msg: read_floor_acceleration(msg, n_stories)), 'accel')]
        if self._load_cell:
            readers.append((topics.APPLIED_FORCE, JointState, force_format(n_actuators).reader(
                lambda msg: read_force(msg, n_actuators)), 'force'))
        for topic, msg_type, reader, kind in readers:
            self.create_subscription(
                msg_type, topic, lambda data, topic=topic, reader=reader, kind=kind:
                    self._on_measurement(topic, reader, data, kind), topics.LOOP_QOS, raw=True)

    def _check(self, values):
        """Refuse a change of the design in adaptive mode; else check as the fixed mode does."""
        if self._adaptive is not None:
            for name in (*DESIGN_PARAMETERS, 'enabled'):
                old = self.get_parameter(name).value
                if not _same(values[name], old):
                    raise ParameterError(
                        f'{name}: fixed in adaptive mode (the controller re-designs for the '
                        'estimated delay itself); start the node with adaptive: false to set it')
        return super()._check(values)

    def _stop_background(self):
        """Stop a background design, and the estimator process of the adaptive mode."""
        super()._stop_background()
        if self._worker is not None:
            self._worker.close()
            self._worker = None
        self._adaptive = None

    def adapt(self, stamp, z):
        """At the state Z(k) stamped ``stamp``: take the worker's answers, let the law switch."""
        adaptive, worker = self._adaptive, self._worker
        if adaptive is None:
            return
        if self._joined is None:
            self._joined = not self._started_at_rest(stamp, z)
            self._first = stamp // self._step
        wait = self._wait
        while worker.outstanding and not worker.failure:
            for answer in worker.answers(wait):
                self._take(answer)
            if not wait:
                break
        switches = len(adaptive.switches)
        adaptive.boundary(z, stamp // self._step - self._first)
        if len(adaptive.switches) > switches:
            switch = adaptive.switches[-1]
            self.get_logger().info(
                f'adaptive: switched from design delay {switch.old_delay:.6g} s to '
                f'{switch.new_delay:.6g} s at the state stamped {stamp} ns (estimate '
                f'{adaptive.estimate.delay:.6g} s, confidence {adaptive.estimate.confidence:.3f}'
                f'; command jump {switch.jump:.4g} N, blended over {switch.blend_samples} '
                'samples)')

    def _started_at_rest(self, stamp, z):
        """Return True if the first state, Z(k) stamped ``stamp``, is the episode's at rest."""
        return not np.any(z)

    def issued(self, stamp, u):
        """Keep the command issued at ``stamp`` for the estimator (adaptive mode only)."""
        if self._adaptive is not None:
            self._sample(stamp)['command'] = (u, self._adaptive.design.delay)
            self._complete(stamp)

    def made_up(self, stamp, u):
        """Keep the force ``u`` the actuator held for the lost sample ``stamp`` (adaptive)."""
        if self._adaptive is not None and stamp > self._sent:
            self._sample(stamp)['command'] = (u, self._adaptive.design.delay)
            self._complete(stamp)

    def adaptive_values(self):
        """Return the adaptive mode's entries of the /diagnostics status ({} when fixed)."""
        if self._adaptive is None:
            return {}
        status = self._adaptive.status()
        switches = self._adaptive.switches
        last = switches[-1] if switches else None
        return {
            'adaptive.estimate_s': f'{status["estimate"]:.6f}',
            'adaptive.confidence': f'{status["confidence"]:.3f}',
            'adaptive.design_delay_s': f'{status["design_delay"]:.6f}',
            'adaptive.switches': status['switches'],
            'adaptive.last_switch': '' if last is None else (
                f'{last.old_delay:.6f} -> {last.new_delay:.6f} s at sample {last.sample}, '
                f'jump {last.jump:.4g} N, blended over {last.blend_samples} samples'),
            'adaptive.refusals': status['refusals'],
            'adaptive.last_refusal': status['last_refusal'],
            'adaptive.samples_behind': self._worker.outstanding if self._worker else 0,
            'adaptive.samples_left_out': self._left_out,
            'adaptive.estimator_error': self._estimator_error}

    def health_warning(self):
        """Return why the adaptive mode warns: a refusal since the last switch, a lost worker."""
        if self._adaptive is None:
            return ''
        if self._worker is not None and self._worker.failure:
            return f'adaptive: {self._worker.failure}; keeping the design in use'
        status = self._adaptive.status()
        return f'adaptive: {status["last_refusal"]}' if status['level'] == 'WARN' else ''

    @property
    def design(self):
        """The lqr.Design in use (adaptive: the one switched to last); None while disabled."""
        if not self._active_config.enabled:
            return None
        return self._active_config.design if self._adaptive is None else self._adaptive.design

    @property
    def adaptive_law(self):
        """The core.adaptive.AdaptiveLaw of the adaptive mode (None with ``adaptive: false``)."""
        return self._adaptive

    def _take(self, answer):
        adaptive = self._adaptive
        if answer[0] == SAMPLE:
            _, k, estimate, error = answer
            if error:
                self._estimator_error = error
            refused = len(adaptive.refusals)
            adaptive.review(estimate, k - self._first)   # lost samples counted: the dwell is time
            self._publish_estimate(k, estimate)
            if len(adaptive.refusals) > refused:
                self._warn_refusal()
            if adaptive.requested is not None and self._asked != adaptive.requested:
                self._asked = adaptive.requested
                self._worker.send(DESIGN, self._asked)
            return
        _, delay, design, reason = answer
        self._asked = None
        if design is None:
            adaptive.refuse(delay, f'design for {delay:.6g} s failed: {reason}')
            self.get_logger().warning(f'adaptive: design for {delay:.6g} s failed ({reason}); '
                                      'keeping the design in use')
            return
        before = len(adaptive.refusals)
        adaptive.offer(design)
        if len(adaptive.refusals) > before:
            self._warn_refusal()

    def _publish_estimate(self, k, estimate):
        """Publish sample k's estimate with the design delay that issued its command."""
        designed = self._designed
        while designed and designed[0][0] < k:
            designed.popleft()
        if designed and designed[0][0] == k:
            _, stamp, design_delay = designed.popleft()
            self._delay_pub.publish(adaptive_delay_message(
                stamp, estimate.delay, estimate.confidence, design_delay))

    def _warn_refusal(self):
        self.get_logger().warning(f'adaptive: {self._adaptive.refusals[-1].reason}',
                                  throttle_duration_sec=REFUSAL_LOG_PERIOD)

    def _sample(self, stamp):
        samples = self._samples
        if stamp not in samples:
            samples[stamp] = {}
            if len(samples) > KEEP_SAMPLES:
                del samples[min(samples)]
        return samples[stamp]

    def _on_measurement(self, topic, reader, data, kind):
        sample = self.guard.read(topic, reader, data, MONOTONIC if kind == 'force' else STRICT)
        if sample is None:
            return
        stamp, values = sample
        if kind == 'force':
            self._forces.append((stamp, values))
            return
        self._sample(stamp)[kind] = values
        self._complete(stamp)

    def _complete(self, stamp):
        """Send sample k to the worker once its command, ground and accelerations are in.

        In lockstep the accelerations at kT come after the command (the plant needs the force
        first), in real time with the state; samples go in order, those between the last one
        sent and this one in its gap (see the module docstring).
        """
        sample = self._samples[stamp]
        if len(sample) < 3 or self._worker is None or stamp <= self._sent:
            return
        del self._samples[stamp]
        self._pass_over(stamp)
        self._sent = stamp
        worker = self._worker
        command, design_delay = sample['command']
        command = np.asarray(command, float)
        if not self._wait and (not worker.ready or worker.outstanding >= MAX_BEHIND):
            self._left_out += 1
            self._into_gap(command, None, sample['ground'][0], self._force_at(stamp))
            return
        force = self._force_at(stamp)
        gap = [UNKNOWN] * self._gap_lost + list(self._gap)
        self._gap.clear()
        self._gap_lost = False
        self._designed.append((stamp // self._step, stamp, design_delay))
        self._worker.send(SAMPLE, stamp // self._step, command, sample['accel'],
                          sample['ground'][0], force, gap)

    def _pass_over(self, stamp):
        """Put the samples between the last one sent and ``stamp`` in the gap, in order."""
        step, sent = self._step, self._sent
        if sent < 0:   # the first: the forces in flight unknown if joining a running episode
            self._gap_lost = bool(self._joined)
            return
        missing = (stamp - sent) // step - 1
        self._gap_lost |= missing > KEEP_SAMPLES
        for s in range(stamp - min(missing, KEEP_SAMPLES) * step, stamp, step):
            known = self._samples.pop(s, {})
            command = known.get('command', (None,))[0]
            self._into_gap(None if command is None else np.asarray(command, float),
                           known.get('accel'), known.get('ground', (None,))[0],
                           self._force_at(s))

    def _into_gap(self, *sample):
        """Add (command, accel, ground, force) to the gap (letting its oldest go if full)."""
        self._gap_lost |= len(self._gap) == self._gap.maxlen
        self._gap.append(sample)

    def _force_at(self, stamp):
        """Return the force acting at ``stamp`` with a load cell (None without one)."""
        if not self._load_cell:
            return None
        # The last one released at or before it (zero before any).
        forces = self._forces
        index = bisect.bisect_right(forces, stamp, key=lambda item: item[0])
        force = forces[index - 1][1] if index else np.zeros(self._n_actuators)
        del forces[:max(index - 1, 0)]
        return force


def _as_tuple(sample):
    """Return (stamp, (value,)) of read_ground's (stamp, value), as the wire reader gives."""
    stamp, value = sample
    return stamp, (value,)


def _same(new, old):
    """Return True if a parameter's new value is its old one (lists compared entry by entry)."""
    if isinstance(new, (list, tuple)) or hasattr(old, '__len__') and not isinstance(old, str):
        return list(new) == list(old)
    return new == old
