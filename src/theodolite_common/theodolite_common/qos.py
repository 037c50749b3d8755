"""QoS per stream (README "Graph" documents each topic's choice).

Every stream is reliable so that lockstep never loses a sample and a recording has
no gaps. Reliable KEEP_LAST still drops the oldest samples when a reader falls more
than ``depth`` behind, so the depths give a slow reader (a recorder, a tuner in a busy
process) a second of slack at 1 kHz; a controller that keeps up is not delayed by them.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: encoder, motor_voltage, applied_voltage: the 1 kHz loop itself
LOOP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: plant_truth, controller_state: diagnostics at 1 kHz
DIAGNOSTIC = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: reference: latched, so a controller started later still gets the current target
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: /clock in lockstep (rclpy's time source subscribes best effort, depth 1)
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
