"""QoS profiles of the ocmpc graph's topics (`topics` has their names): the one place nodes and
tests read them from. Kept apart from the names so that code which only names topics (launch
descriptions, docs checks, the demo's node lists) imports no rclpy."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

# Camera images: reliable, keep only the last 2. Measured with qhd frames (1.5-2 MB) through the
# demo graph on the 2-core VM: best effort (keep last 5) delivered 0.2-0.7 of 2 frames/s to each
# subscriber (lost fragments), reliable keep-last-2 all 2; keep-last still never backs up. A
# camera driver must publish reliable for these subscriptions to match.
SENSOR_QOS = QoSProfile(
    depth=2, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
RELIABLE_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# reliable, keep only the newest: a consumer slower than the stream takes the latest sample, never
# a queue
LATEST_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
LATCHED_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
# tf2's static QoS (StaticListenerQoS): latched, and deep enough to take one sample from each of
# many static broadcasters (calibration, camera driver, robot_state_publisher)
TF_STATIC_QOS = QoSProfile(
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
