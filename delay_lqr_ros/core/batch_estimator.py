"""The batched core under acceleration feedback: each case with its sensors, noise and filter.

:func:`run_cases` runs the cases of :func:`.batch.simulate_cases`: those fed the exact state
through :func:`.batch_loop.sample_loop` (untouched), those fed a Kalman estimate
(``feedback='acceleration'`` of :func:`.simulation.simulate`) through :func:`filtered_loop`.
That loop is numpy over the cases (the first axis), one sample at a time, in the reference's
order: the measurements of kT (the force acting just after kT, U(k - max(l_a, 1)), plus the
case's seeded noise, :meth:`.sensors.SensorNoise.draws`), the filter's one product
(:attr:`.estimator.DelayAwareEstimator.step_matrix`), the law's command, the force limit, and
the plant's sample as :mod:`.batch_loop` takes it (:func:`.batch_loop._building_step`,
:func:`.batch_loop._late_weight`).  Each case's filter is built as ``simulate`` builds it
(default covariances, the design's delay); its sensors' building is the filter's model, which
may differ from the plant the case integrates (model error).
"""

from dataclasses import dataclass

import numpy as np

from .batch_loop import _building_step, _late_weight, BatchError, padded_gains, sample_loop
from .discretization import decompose_delay, discretize, SampleIntegrator
from .estimator import DelayAwareEstimator
from .force_schedule import delay_ns, delay_window
from .output_stability import (output_feedback_closed_loop_matrix,
                               output_feedback_spectral_radius)
from .sensors import check_seed, NOISE_BLOCK, SensorNoise, Sensors
from .simulation import is_diverged
from .stability import spectral_radius

FILTERED_CHUNK = 512
"""Filtered cases run together at most (their command histories are kept whole)."""


@dataclass(frozen=True)
class SensorFeedback:
    """Acceleration feedback of one case: the sensors (channels, noise RMS) and the seed.

    Parameters
    ----------
    sensors : Sensors
        Their building is the filter's model.
    seed : int
        ``sensor_seed`` of the noise (:class:`.sensors.SensorNoise`).
    """

    sensors: Sensors
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.sensors, Sensors):
            raise BatchError(f'sensors: expected a Sensors, got {type(self.sensors).__name__}')
        object.__setattr__(self, 'seed', check_seed(self.seed))


def feedback_cases(feedback, designs, plants) -> list:
    """Return one SensorFeedback or None (full state) per case, after checking them.

    An uncontrolled case (design None) has nothing to feed: None.
    """
    if feedback is None:
        return [None] * len(designs)
    feedback = list(feedback)
    if len(feedback) != len(designs):
        raise BatchError(f'feedback: expected one entry per case ({len(designs)}), got '
                         f'{len(feedback)}')
    for c, (entry, plant) in enumerate(zip(feedback, plants)):
        if entry is None:
            continue
        if not isinstance(entry, SensorFeedback):
            raise BatchError(f'feedback[{c}]: expected None (full state) or a SensorFeedback, '
                             f'got {type(entry).__name__}')
        model = entry.sensors.building
        if (model.n_stories, model.n_actuators) != (plant.n_stories, plant.n_actuators):
            raise BatchError(f'feedback[{c}]: sensors of a building of {model.n_stories} '
                             f'stories and {model.n_actuators} actuators on a plant of '
                             f'{plant.n_stories} and {plant.n_actuators}')
    return [entry if design is not None else None for entry, design in zip(feedback, designs)]


def run_cases(plants, sample_period, ground, designs, delays, force_limit, progress,
              feedback) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Run full-state and filtered cases; return as :func:`.batch_loop.sample_loop` does.

    ``feedback`` is :func:`feedback_cases`'s list; with no filtered case this is
    ``sample_loop`` itself.
    """
    filtered = [c for c, entry in enumerate(feedback) if entry is not None]
    if not filtered:
        return sample_loop(plants, sample_period, ground, designs, delays, force_limit,
                           progress)
    state = [c for c, entry in enumerate(feedback) if entry is None]
    cases = len(designs)
    n_stories, n_actuators = plants[0].n_stories, plants[0].n_actuators
    maxima = [np.zeros((cases, m)) for m in (n_stories, n_stories, n_actuators, n_actuators)]
    squares = np.zeros((cases, n_stories))
    recorded = np.zeros(cases, dtype=int)
    for rows, loop in ((state, sample_loop), (filtered, filtered_loop)):
        if not rows:
            continue
        pick = [plants[c] for c in rows], [designs[c] for c in rows], [delays[c] for c in rows]
        extra = (None,) if loop is sample_loop else (progress, [feedback[c] for c in rows])
        part_maxima, part_squares, part_recorded = loop(pick[0], sample_period, ground,
                                                        pick[1], pick[2], force_limit, *extra)
        for full, part in zip(maxima, part_maxima):
            full[rows] = part
        squares[rows], recorded[rows] = part_squares, part_recorded
    return maxima, squares, recorded


def filtered_loop(plants, sample_period, ground, designs, delays, force_limit, progress,
                  feedback) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Run cases under acceleration feedback (every design given); as ``sample_loop`` returns.

    Batches of more than :data:`FILTERED_CHUNK` cases run in chunks of that many.
    """
    ground = np.asarray(ground, dtype=float)
    n_samples, cases = ground.size - 1, len(designs)
    n_stories, n_actuators = plants[0].n_stories, plants[0].n_actuators
    maxima = [np.zeros((cases, m)) for m in (n_stories, n_stories, n_actuators, n_actuators)]
    squares = np.zeros((cases, n_stories))
    recorded = np.zeros(cases, dtype=int)
    distinct = {plant: (SampleIntegrator(*plant.state_space(), sample_period),
                        plant.absolute_acceleration_output()) for plant in dict.fromkeys(plants)}
    filters, reported = {}, 0
    for first in range(0, cases, FILTERED_CHUNK):
        rows = slice(first, min(first + FILTERED_CHUNK, cases))
        chunk = _FilteredChunk(plants[rows], distinct, sample_period, designs[rows],
                               delays[rows], force_limit, feedback[rows], filters)
        part_maxima, squares[rows], recorded[rows] = chunk.run(ground)
        for full, part in zip(maxima, part_maxima):
            full[rows] = part
        done = n_samples * rows.stop // cases
        if progress is not None and done > reported:
            progress(done - reported)
        reported = done
    return maxima, squares, recorded


def case_filter(filters: dict, sensors: Sensors, sample_period: float,
                design_delay: float) -> DelayAwareEstimator:
    """Return the filter of a case, one per (sensors, design delay) in ``filters``.

    Only its matrices are used (never its per-sample state), so cases may share one.
    """
    key = (sensors, design_delay)
    if key not in filters:
        filters[key] = DelayAwareEstimator(sensors, sample_period, design_delay)
    return filters[key]


def loop_radius(plant, sample_period, design, delay, feedback, filters) -> float:
    """Return the closed-loop spectral radius of one case (full state or filtered).

    A filtered case whose filter models the plant itself uses the structure of
    :func:`.output_stability.output_feedback_spectral_radius`; under model error the whole
    matrix of plant, filter and buffer is solved.
    """
    if feedback is None:
        return spectral_radius(plant, sample_period, design, delay)
    estimator = case_filter(filters, feedback.sensors, sample_period, design.delay)
    if feedback.sensors.building == plant:
        return output_feedback_spectral_radius(sample_period, design, estimator, delay)
    actual_l, lead = decompose_delay(delay, sample_period)
    a, b, _ = plant.state_space()
    f, ga, gb = discretize(a, b, sample_period, lead)
    closed = output_feedback_closed_loop_matrix(f, ga, gb, actual_l, design, estimator)
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


MAX_GROUPS = 16
"""Most distinct matrices of a product run as one 2-D product each; more run stacked."""


class _Product:
    """matrices[c] @ vectors[c] for every case c: (C, p, q) by (C, q) -> (C, p).

    One 2-D product per distinct matrix (cases of one design, plant or filter share theirs),
    or one stacked product when there are more than :data:`MAX_GROUPS`.
    """

    def __init__(self, matrices):
        matrices = np.ascontiguousarray(matrices)
        groups = {}
        for c, matrix in enumerate(matrices):
            groups.setdefault(matrix.tobytes(), []).append(c)
        self.stacked = matrices if len(groups) > MAX_GROUPS else None
        self.groups = [(matrices[rows[0]].T.copy(), np.array(rows)) for rows in groups.values()]
        self.shape = matrices.shape[:2]

    def __call__(self, vectors):
        """Return the products, shape (C, p)."""
        if self.stacked is not None:
            return np.matmul(self.stacked, vectors[:, :, None])[:, :, 0]
        if len(self.groups) == 1:
            return vectors @ self.groups[0][0]
        out = np.empty(self.shape)
        for transposed, rows in self.groups:
            out[rows] = vectors[rows] @ transposed
        return out


class _FilteredChunk:
    """The cases of one chunk: their matrices stacked over the first axis, and the loop."""

    def __init__(self, plants, distinct, sample_period, designs, delays, force_limit, feedback,
                 filters):
        cases = len(designs)
        n_states, n_actuators = 2 * plants[0].n_stories, plants[0].n_actuators
        period_ns = next(iter(distinct.values()))[0].period_ns
        actual_l, releases = delay_window([delay_ns(x, sample_period) for x in delays],
                                          period_ns)
        first_ns = releases[:, 1]
        self.fractional = first_ns < period_ns
        self.plant_step = np.stack([_building_step(*distinct[p]) for p in plants])
        late = {}
        for plant, first in zip(plants, first_ns.tolist()):
            if (plant, first) not in late:
                late[plant, first] = _late_weight(distinct[plant][0], first)
        self.late = np.stack([late[p, f] for p, f in zip(plants, first_ns.tolist())])
        estimators = [case_filter(filters, entry.sensors, sample_period, design.delay)
                      for entry, design in zip(feedback, designs)]
        sensors = [entry.sensors for entry in feedback]
        filter_l = np.array([e.delay_periods for e in estimators])
        # The sensors see U(k - max(l_a, 1)), as simulate() reads the actual delay.
        seen = np.array([max(decompose_delay(x, sample_period)[0], 1) for x in delays])
        self.pad = pad = int(max(1, *actual_l, *seen, *(filter_l + 1),
                                 *(d.delay_periods for d in designs)))
        channels = max(s.n_structural for s in sensors)
        width = n_states + 2 * n_actuators + 2
        self.filter_step = np.zeros((cases, n_states, width + channels))
        self.output = np.zeros((cases, channels, n_states))
        self.feedthrough = np.zeros((cases, channels, n_actuators))
        for c, (estimator, sensor) in enumerate(zip(estimators, sensors)):
            m = sensor.n_structural
            self.filter_step[c, :, :width + m] = estimator.step_matrix
            self.output[c, :m], self.feedthrough[c, :m] = sensor.output()
        self.measured = np.array([float(s.ground) for s in sensors])
        self.noise = [SensorNoise(entry.sensors, entry.seed) for entry in feedback]
        self.channels = [s.n_structural for s in sensors]
        self.state_gain, self.history_gain = padded_gains(designs, n_states, n_actuators, pad)
        # Places, in the histories (index pad + j: U(j)), of the forces each case needs at
        # sample k, relative to k: the plant's U(k-l_a) and U(k-l_a+1), the measured
        # U(k-max(l_a,1)), the filter's U(k-1-l_e) and U(k-l_e) (none for l_e = 0).
        self.plant_first = pad - actual_l
        self.plant_second = self.plant_first + self.fractional
        self.measured_at = pad - seen
        self.filter_first = pad - 1 - filter_l
        self.filter_second = pad - filter_l
        self.filter_has_second = (filter_l > 0).astype(float)[:, None]
        for name in ('plant_step', 'late', 'filter_step', 'output', 'feedthrough',
                     'state_gain', 'history_gain'):
            setattr(self, name, _Product(getattr(self, name)))
        self.force_limit = force_limit
        self.period_s = period_ns / 1e9
        self.shape = (cases, n_states, n_actuators, channels)

    def run(self, ground):
        """Run the episode; return the peaks, the sums of squared drifts and samples recorded."""
        n_samples = ground.size - 1
        cases, n_states, n_actuators, channels = self.shape
        n_stories, pad, limit = n_states // 2, self.pad, self.force_limit
        issued = np.zeros((cases, pad + n_samples, n_actuators))
        forces = np.zeros((cases, pad + n_samples, n_actuators))
        every = np.arange(cases)
        z = np.zeros((cases, n_states))
        x_hat = np.zeros((cases, n_states))
        drift, accel = np.zeros((cases, n_stories)), np.zeros((cases, n_stories))
        command, applied = np.zeros((cases, n_actuators)), np.zeros((cases, n_actuators))
        squares = np.zeros((cases, n_stories))
        live, alive, any_dead = np.ones(cases, dtype=bool), np.ones((cases, 1)), False
        recorded = np.full(cases, n_samples)
        width = n_states + 2 * n_actuators + 2
        inputs = np.zeros((cases, width + channels))
        plant_inputs = np.zeros((cases, n_states + n_actuators + 2))
        previous_ground = np.zeros(cases)
        for k in range(n_samples):
            diverged = is_diverged(z) & live
            if diverged.any():
                # A dead case stays at rest: zero state, commands and (below) ground.
                recorded[diverged] = k
                live &= ~diverged
                alive[:, 0], any_dead = live, True
                z[diverged] = x_hat[diverged] = 0.0
                issued[diverged] = forces[diverged] = 0.0
            np.maximum(drift, np.abs(z[:, :n_stories]), out=drift)
            squares += z[:, :n_stories] ** 2
            if k % NOISE_BLOCK == 0:
                noise = self._noise(min(NOISE_BLOCK, n_samples - k))
            drawn = noise[:, k % NOISE_BLOCK]
            y = (self.output(z) + self.feedthrough(forces[every, k + self.measured_at])
                 + drawn[:, :channels])
            measured_ground = (ground[k] + drawn[:, channels]) * self.measured
            inputs[:, :n_states] = x_hat
            inputs[:, n_states:n_states + n_actuators] = forces[every, k + self.filter_first]
            inputs[:, n_states + n_actuators:width - 2] = (
                forces[every, k + self.filter_second] * self.filter_has_second)
            inputs[:, width - 2] = previous_ground
            # The first estimate starts from rest: x_hat(0|0) = K y(0), no ground term.
            inputs[:, width - 1] = measured_ground if k else 0.0
            inputs[:, width:] = y
            x_hat = self.filter_step(inputs)
            previous_ground = measured_ground
            history = issued[:, k:k + pad].reshape(cases, pad * n_actuators)
            u = -(self.state_gain(x_hat) + self.history_gain(history))
            if any_dead:
                u *= alive
            issued[:, pad + k] = u
            forces[:, pad + k] = np.clip(u, -limit, limit) if limit > 0 else u
            np.maximum(command, np.abs(u), out=command)
            first = forces[every, k + self.plant_first]
            second = forces[every, k + self.plant_second]
            np.maximum(applied, np.abs(first), out=applied)
            np.maximum(applied, np.abs(second), out=applied)
            plant_inputs[:, :n_states] = z
            plant_inputs[:, n_states:n_states + n_actuators] = first
            plant_inputs[:, -2] = ground[k]
            plant_inputs[:, -1] = (ground[k + 1] - ground[k]) / self.period_s
            if any_dead:
                plant_inputs[:, -2:] *= alive
            out = self.plant_step(plant_inputs)
            np.maximum(accel, np.abs(out[:, n_states:]), out=accel)
            z = out[:, :n_states] + self.late(second - first)
        return [drift, accel, command, applied], squares, recorded

    def _noise(self, count):
        """Return the next ``count`` samples of every case's noise, (C, count, channels + 1).

        The structural channels first (padded with 0), the ground's last.
        """
        cases, _, _, channels = self.shape
        block = np.zeros((cases, count, channels + 1))
        for c, (noise, m) in enumerate(zip(self.noise, self.channels)):
            drawn = noise.draws(count)
            block[c, :, :m] = drawn[:, :m]
            if self.measured[c]:
                block[c, :, channels] = drawn[:, m]
        return block
