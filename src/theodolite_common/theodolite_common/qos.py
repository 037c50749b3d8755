"""QoS per stream (README "Graph" documents each topic's choice).

Every stream is reliable so that lockstep never loses a sample and a recording has
no gaps. Reliable KEEP_LAST still drops the oldest samples when a reader falls more
than ``depth`` behind, so publishers keep 1 s at 1 kHz for a slow reader (a recorder,
a tuner in a busy process). Deeper histories were tried: 10000 made Fast DDS slow to
start and starved the nodes under bursts. Queued
commands cannot drive the motor after a stall: the plant's watchdog ages each command
from the time it was sent. A reliable writer frees what its readers acknowledged on
each heartbeat: the nodes run Fast DDS with a 50 ms one (theodolite_common.dds).
In lockstep the loop's own writers are KEEP_ALL instead (:data:`LOCKSTEP`): simulated
time waits for a reader that falls behind rather than lose its samples
(theodolite_common.backpressure).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _keep_last(
    depth: int,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability
    )


#: encoder, motor_voltage: the 1 kHz loop itself
LOOP = _keep_last(1000)
#: plant_truth, controller_state: diagnostics at 1 kHz
DIAGNOSTIC = _keep_last(1000)
#: the plant's and the controller's writers of the LOOP and DIAGNOSTIC streams in
#: lockstep: every sample kept until each reliable reader has it (up to Fast DDS's
#: 5000, then the write waits: theodolite_common.backpressure.WaitingPublisher)
LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: the plant's realtime command reader: a zero-order hold applies the newest command
#: only, and a reader that keeps no other costs nothing more under a flood
NEWEST = _keep_last(1)
#: reference: latched, so a controller started later still gets the current target
LATCHED = _keep_last(1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: a viewer of the loop (theodolite-live): best effort, newest only, so the loop's
#: reliable publishers never wait for it (a latched topic is read with LATCHED)
VIEWER = _keep_last(1, reliability=ReliabilityPolicy.BEST_EFFORT)
#: /clock in lockstep (rclpy's time source subscribes best effort, depth 1)
CLOCK = _keep_last(1)
