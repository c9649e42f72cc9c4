"""What the CTR node packages share (ROS side; ``ctr_core`` stays ROS-free)."""

from ctr_ros_util.node_main import run_node

__all__ = ["run_node"]
