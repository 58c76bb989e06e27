"""MCAP recording and reading in the rosbag2 layout, without rclpy.

``McapBagWriter`` stores serialized CDR messages with rosbag2-identical ``ros2msg``
schemas and ``metadata.yaml``; ``read_messages`` and ``topic_types`` read them back,
also from files a killed recorder left without a footer.
"""
from sdc_guidance.bag.message_definitions import (
    MessageDefinitionNotFoundError,
    get_message_definition,
)
from sdc_guidance.bag.reader import BagMessage, TruncatedBagWarning, read_messages, topic_types
from sdc_guidance.bag.writer import McapBagWriter

__all__ = [
    'BagMessage',
    'McapBagWriter',
    'MessageDefinitionNotFoundError',
    'TruncatedBagWarning',
    'get_message_definition',
    'read_messages',
    'topic_types',
]
