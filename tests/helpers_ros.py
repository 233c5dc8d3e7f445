"""ROS 2 message definitions for the bags the tests write with mcap_ros2's writer: each as a
ROS 2 bag's MCAP schema holds it, the message's .msg text and then, after a line of ``=``,
every message type it uses. Written out here from the sensor_msgs and std_msgs packages, not
taken from the project's own (master/viewer_messages.py)."""

from __future__ import annotations

JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

FLOAT64_MULTI_ARRAY = """std_msgs/MultiArrayLayout layout
float64[] data
================================================================================
MSG: std_msgs/MultiArrayLayout
MultiArrayDimension[] dim
uint32 data_offset
================================================================================
MSG: std_msgs/MultiArrayDimension
string label
uint32 size
uint32 stride
"""

INT32_MULTI_ARRAY = FLOAT64_MULTI_ARRAY.replace("float64[] data", "int32[] data")
