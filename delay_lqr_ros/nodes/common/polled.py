"""Loop inputs a node takes itself, in its own ticks, instead of the executor: polled.

The EventsExecutor takes each message of a subscription as one event, in the same queue as
the node's timers, and wakes its thread for it.  A flood faster than that thread takes it
(25,000 messages a second on a loop topic, issue 23) grows the queue without bound: the
messages themselves stay within the subscription's KEEP_LAST depth, their events do not, and
the loop's own timer and messages wait behind them until every sample is late.  Polled, a
message costs its take and no event (``bench/bench_polled.py``; docs/realtime.md, "Polled
inputs").

A polled subscription is hidden from every executor (:attr:`PolledInputs.subscriptions`,
which the executors read to find what to spin), and :meth:`PolledInputs.take_polled` takes
what it holds: at most its depth at a time, so that one call's work is bounded whatever
arrives.  A call that finds the depth full counts a drop ``cache_full`` in the node's input
guard: older messages may then have been overwritten in the middleware unread, which no
middleware event counts (a count of such calls, not of the messages).  A timer every
:data:`POLL_PERIOD` (or the period the node asks) takes them too, so that nothing waits unseen
while the node's own ticks do not run (before and after an episode).  Each message comes with
the instant the middleware received it (``received_timestamp``, the system clock, as
:func:`.wall_clock.now_ns`): a message taken late still says when it arrived.
"""

from .executor import timer_callback
from .loop_publishers import PublisherCheck
from .wall_clock import wall_clock
from ..transport import topics

POLL_PERIOD = 0.005
"""Period [s] of the wall-clock timer that takes the polled inputs besides the node's ticks."""


class PolledInputs:
    """Mixin of a LoopNode: subscriptions the node takes in its ticks (see the module).

    Parameters
    ----------
    *args, **kwargs
        Those of the node class it is mixed into.
    """

    def __init__(self, *args, **kwargs):
        self._polled = {}
        self._poll_timer = None
        super().__init__(*args, **kwargs)

    @property
    def subscriptions(self):
        """The subscriptions an executor spins: all but the polled ones."""
        return (sub for sub in super().subscriptions if sub not in self._polled)

    @property
    def all_subscriptions(self):
        """Every subscription of the node, the polled ones included."""
        return list(super().subscriptions)

    def create_polled_subscription(self, msg_type, topic, callback, qos, period=POLL_PERIOD):
        """Create a raw subscription that :meth:`take_polled` takes, never an executor.

        Parameters
        ----------
        msg_type : type
            Message class.
        topic : str
        callback : callable
            ``callback(data, received_ns)``: the serialized message and the instant [ns, the
            system clock] the middleware received it.  On a loop topic a message of another
            publisher than the loop's is dropped as ``stranger`` instead, where the message
            says who published it (:class:`.loop_publishers.PublisherCheck`).
        qos : rclpy.qos.QoSProfile
            Its depth bounds what one call of :meth:`take_polled` takes from it.
        period : float
            Period [s] of the node's poll timer, made with its first polled subscription.

        Returns
        -------
        rclpy.subscription.Subscription
        """
        subscription = self.create_subscription(msg_type, topic, callback, qos, raw=True)
        peer = topics.LOOP_PUBLISHER.get(topic)
        check = PublisherCheck(self, subscription.topic_name, peer) if peer else None
        self._polled[subscription] = (topic, callback, qos.depth, check)
        if self._poll_timer is None:
            self._poll_timer = self.create_timer(
                period, timer_callback(self.take_polled), clock=wall_clock())
        return subscription

    def create_loop_input(self, msg_type, topic, callback, qos, polled, period=POLL_PERIOD,
                          arrival=True):
        """Create a raw subscription, polled (:meth:`create_polled_subscription`) or spun.

        ``callback(data, received_ns)`` when polled, ``callback(data)`` when spun; with
        ``arrival`` false ``callback(data)`` in both.
        """
        if polled:
            if not arrival:
                def take(data, _received, receive=callback):
                    receive(data)
                callback = take
            return self.create_polled_subscription(msg_type, topic, callback, qos, period)
        return self.create_subscription(msg_type, topic, callback, qos, raw=True)

    def take_polled(self):
        """Take what every polled subscription holds, at most its depth each; return how many."""
        taken = 0
        for subscription, (topic, callback, depth, check) in list(self._polled.items()):
            take, msg_type = subscription.handle.take_message, subscription.msg_type
            count = 0
            while count < depth and subscription in self._polled:
                message = take(msg_type, True)
                if message is None:
                    break
                count += 1
                info = message[1]
                if check is not None and check.refuses(info.get('publisher_gid')):
                    self.guard.drop(topic, 'stranger', f'{topic}: from another publisher than '
                                    f"the loop's {check.peer}")
                    continue
                callback(message[0], info['received_timestamp'])
            if count == depth:
                self.guard.drop(topic, 'cache_full', f'{topic}: {depth} messages waited at once, '
                                'its depth: older ones may have been overwritten unread')
            taken += count
        return taken

    def destroy_subscription(self, subscription):
        """Destroy a subscription, polled or not."""
        self._polled.pop(subscription, None)
        return super().destroy_subscription(subscription)

    def destroy_timer(self, timer):
        """Destroy a timer (the poll timer: polled subscriptions made later make a new one)."""
        if timer is self._poll_timer:
            self._poll_timer = None
        return super().destroy_timer(timer)
