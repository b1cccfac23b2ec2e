"""QoS profiles of the planner interface's topics (:mod:`planner_scp.ros.interface`)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: QoS of the request/answer topics: reliable, volatile, a few deep.
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST)
#: Latched topics (registration, zones, current segment): late joiners get the last message.
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
#: Subscribers of latched topics keep more than one sample: several writers (e.g. every planner on
#: mob/planner/register) deliver their last message at once, and a depth of 1 would drop all but one.
LATCHED_SUB = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST)
