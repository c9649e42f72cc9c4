"""What the CTR node packages share (ROS side; ``ctr_core`` stays ROS-free)."""

from ctr_ros_util.node_main import run_node
from ctr_ros_util.parameters import declare_settings
from ctr_ros_util.publishing import CountedPublisher, create_counted_publisher

__all__ = ["CountedPublisher", "create_counted_publisher", "declare_settings", "run_node"]
