"""Bag layer: rosbag2-compatible MCAP recording, inspection and recovery.

- :mod:`.writer`: :class:`~.writer.Rosbag2McapWriter` and helpers (pure library, no rclpy).
- :mod:`.recorder_node`: the ``bag_recorder`` node (rclpy).
- :mod:`.cli`: ``scripts/bag info|export|recover``.
- :mod:`.ros_args`: the check that a command-line ``-p`` value reached the node.

Only the writer's names are re-exported here so that importing the package never pulls in
rclpy or matplotlib.
"""

from .writer import (
    BagError,
    MessageDefinition,
    MessageDefinitionNotFoundError,
    Rosbag2McapWriter,
    TopicInfo,
    full_definition,
    message_definition,
    qos_profile,
    recover_bag,
    scan_mcap,
    type_hash_from_share,
)

__all__ = [
    "BagError",
    "MessageDefinition",
    "MessageDefinitionNotFoundError",
    "Rosbag2McapWriter",
    "TopicInfo",
    "full_definition",
    "message_definition",
    "qos_profile",
    "recover_bag",
    "scan_mcap",
    "type_hash_from_share",
]
