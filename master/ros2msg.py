"""What the recorder, the viewer channels and the events channel share of ROS 2 messages: the
CDR encapsulation header, and the dependency blocks that a ros2msg schema appends to the
message's own fields (the standard types std_msgs/Header and builtin_interfaces/Time)."""

CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian
SEPARATOR = "=" * 80 + "\n"
TIME_DEFINITION = SEPARATOR + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER_DEFINITION = (SEPARATOR + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"
                     "string frame_id\n" + TIME_DEFINITION)
