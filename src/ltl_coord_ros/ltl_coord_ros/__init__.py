"""ROS 2 helpers shared by the nodes and the CLI.

QoS profiles and topic names, the CDR wire codec, stamps, message <-> sample conversions, spinning.
"""
