"""The delay-compensated control law with its own buffer of issued commands."""

import numpy as np

from .finite import all_finite


class ControlLawError(ValueError):
    """A state or a design the control law cannot use."""


class DelayCompensatedLaw:
    """U(k) = -L1 Z(k) - L2 U(k-l) - ... - L_{l+1} U(k-1) (paper eq. 30).

    The law remembers the commands it issued itself, so a new design with a
    longer delay starts from the commands really sent, not from zeros.

    Parameters
    ----------
    design : lqr.Design
        Gain over [Z; U(k-l); ...; U(k-1)].
    n_state : int
        Size of Z (2n).
    r : int
        Number of actuators.
    capacity : int, optional
        Number of past commands kept, at least ``design.l``; size it for the
        longest design delay you will retune to.
    """

    def __init__(self, design, n_state, r, capacity=0):
        self._n_state = n_state
        self._r = r
        self._capacity = max(capacity, design.l)
        # The issued commands, oldest first, the last `capacity` of them in
        # _issued[_end - capacity:_end], so that the last l are one contiguous slice.  Each
        # command is written once; when the buffer is full, the last `capacity` commands
        # move to its front (once every `capacity` commands).
        self._issued = np.zeros((2 * self._capacity, r))
        self._end = self._capacity
        self.retune(design)

    @property
    def design(self):
        """The design in use."""
        return self._design

    @property
    def capacity(self):
        """How many past commands are kept."""
        return self._capacity

    def retune(self, design):
        """Use a new design from the next command on; the history is kept.

        Parameters
        ----------
        design : lqr.Design
        """
        expected = (self._r, self._n_state + design.l * self._r)
        if design.gain.shape != expected:
            raise ControlLawError(
                f'gain: expected shape {expected} for l = {design.l}, got {design.gain.shape}')
        if design.l > self.capacity:
            raise ControlLawError(
                f'design delay needs {design.l} past commands but only {self.capacity} are kept')
        self._design = design
        self._periods = design.l
        # Negated once here (exactly), so that a command is two products and a sum.
        self._minus_state_gain = -design.gain[:, :self._n_state]
        self._minus_history_gain = -design.gain[:, self._n_state:]

    def command(self, z):
        """Compute and record the command for the state ``z``.

        Parameters
        ----------
        z : array_like, shape (n_state,)
            Drifts [m] and drift velocities [m/s]; a tuple of floats (what the
            nodes' wire readers give) is used as it is, the cheapest.

        Returns
        -------
        ndarray, shape (r,)
            Command [N].
        """
        values = z
        if not isinstance(z, tuple) or len(z) != self._n_state:
            z = np.asarray(z, dtype=float)
            if z.shape != (self._n_state,):
                raise ControlLawError(f'state: expected {self._n_state} values, got {z}')
            values = z.tolist()
        if not all_finite(values):
            raise ControlLawError(f'state: expected {self._n_state} finite values, got {z}')
        u = self._minus_state_gain.dot(z)
        periods, end = self._periods, self._end
        if periods:
            u += self._minus_history_gain.dot(self._issued[end - periods:end].ravel())
        if not all_finite(u.tolist()):
            raise ControlLawError(f'command is not finite: {u}')
        if self._capacity:
            if end == len(self._issued):
                self._issued[:self._capacity] = self._issued[self._capacity:]
                end = self._capacity
            self._issued[end] = u
            self._end = end + 1
        return u
