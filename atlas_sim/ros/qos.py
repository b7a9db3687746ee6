"""QoS of atlas topics: reliable, volatile, keep-all, so that nothing is ever dropped.

With KEEP_ALL a writer whose readers lag blocks instead of discarding samples.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

DATA_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
LOCKSTEP_QOS = DATA_QOS
