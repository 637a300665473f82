"""vmserv on ROS 2: the servo node between a camera and a robot, the simulator as a node, and the
network isolation of the project's own runs (docs/ros.md).

The modules here import rclpy and the message packages (the ``ros`` extra of pyproject.toml,
installed by ``scripts/setup.sh``): :mod:`.servo_node`, :mod:`.sim_node`, :mod:`.launch`,
:mod:`.demo`. :mod:`.isolation` needs none of them. Reading bags needs only ``rosbags``
(``vmserv.memory.bag_source``).
"""
