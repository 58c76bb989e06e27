"""MCAP recording and reading in the rosbag2 layout, without rclpy.

``McapBagWriter`` stores serialized CDR messages with rosbag2-identical ``ros2msg``
schemas and ``metadata.yaml``; ``read_messages`` and ``topic_types`` read them back,
also from files a killed recorder left without a footer; ``repair_bag`` makes such a bag
complete again for every other tool.
"""
from sdc_guidance.bag.message_definitions import (
    MessageDefinitionNotFoundError,
    get_message_definition,
)
from sdc_guidance.bag.reader import BagMessage, TruncatedBagWarning, read_messages, topic_types
from sdc_guidance.bag.writer import McapBagWriter
from sdc_guidance.bag.repair import RepairReport, bag_needs_repair, repair_bag

__all__ = [
    'BagMessage',
    'McapBagWriter',
    'MessageDefinitionNotFoundError',
    'RepairReport',
    'TruncatedBagWarning',
    'bag_needs_repair',
    'get_message_definition',
    'read_messages',
    'repair_bag',
    'topic_types',
]
