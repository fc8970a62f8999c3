"""Topic names and QoS profiles shared by the nodes.

Names are relative, so a namespace (``--ros-args -r __ns:=/lab``) moves the
whole loop; only ``/clock`` is absolute, as ROS 2 time requires.  The ``sensors/`` topics
carry what the instruments of a rig give (with their noise), the others the simulated truth.

The loop topics are reliable with a deep history so that nothing is dropped
while a slow subscriber (the recorder) catches up.  They are volatile, so any
reliable publisher or subscriber (``ros2 topic echo``, a user's own
controller) matches them.  The end-of-episode and peaks messages are
transient-local: a subscriber that joins late still receives the last one.
The real-time plant's arrival latencies come in chunks on their own topic, so
that ``episode_end`` keeps a bounded size.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CLOCK = '/clock'
STATE = 'state'
FLOOR_ACCELERATION = 'floor_acceleration'
GROUND_ACCELERATION = 'ground_acceleration'
SENSOR_FLOOR_ACCELERATION = 'sensors/floor_acceleration'
SENSOR_GROUND_ACCELERATION = 'sensors/ground_acceleration'
ACTUATOR_COMMAND = 'actuator_command'
APPLIED_FORCE = 'applied_force'
EPISODE_END = 'episode_end'
ARRIVAL_LATENCIES = 'arrival_latencies'
PEAKS = 'peaks'
PEAKS_REQUEST = 'peaks_request'
PEER_READY = 'peer_ready'
ADAPTIVE_DELAY = 'adaptive_delay'
"""The adaptive controller's estimate, confidence and design delay of each sample (JointState
positions named as :data:`..transport.messages.ADAPTIVE_DELAY_NAMES`); ``adaptive: true`` only."""

LOOP_PUBLISHER = {STATE: 'plant', FLOOR_ACCELERATION: 'plant', GROUND_ACCELERATION: 'plant',
                  ACTUATOR_COMMAND: 'controller', APPLIED_FORCE: 'delay',
                  ADAPTIVE_DELAY: 'controller'}
"""The node that publishes each loop topic (its name, in the loop's namespace)."""

CHANNEL_TOPICS = {'state': STATE, 'accel': FLOOR_ACCELERATION, 'ground': GROUND_ACCELERATION,
                  'command': ACTUATOR_COMMAND, 'applied': APPLIED_FORCE}
"""The topic of each channel the recorder logs (see core.episode_log)."""

LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
"""Samples of the control loop: reliable, volatile, 1000 deep."""

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Episode end and peaks summary: the last message reaches late subscribers."""

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
"""/clock: reliable, so both reliable and best-effort subscribers match."""

READY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The plant's subscription to peer_ready: the last word of each of the three peers."""
