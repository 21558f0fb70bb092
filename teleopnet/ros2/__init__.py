"""ROS 2 over Zenoh: the conventions of rmw_zenoh spoken with eclipse-zenoh, and the bridge that
shows the sites to a ROS 2 graph (``teleop-ros2``).

A process that puts CDR payloads on rmw_zenoh's key expressions, with its attachment, and
declares its liveliness tokens, is a ROS 2 node to every node running ``rmw_zenoh_cpp``; no ROS
installation is needed. The specification is ``docs/design.md`` of the ros2/rmw_zenoh repository
(sections "Topic and Service name mapping to Zenoh key expressions", "Graph Cache" and
"Publishers"), and for the QoS field its ``qos_to_keyexpr`` (``rmw_zenoh_cpp/src/detail/
liveliness_utils.cpp``), which design.md names.

- :mod:`teleopnet.ros2.names`: domain id, names, topic keys, liveliness tokens, the QoS field;
- :mod:`teleopnet.ros2.attachment`: the 33-byte attachment (sequence, source time, GID as
  rmw_zenoh computes it: XXH3-128 of the entity's liveliness token);
- :mod:`teleopnet.ros2.messages`: type hashes and CDR of the messages used, through ``rosbags``;
- :mod:`teleopnet.ros2.node`: a node, its publishers and subscriptions on a Zenoh session;
- :mod:`teleopnet.ros2.inbound`: set-points from ROS 2 messages, bad input counted by reason;
- :mod:`teleopnet.ros2.status`: the session's status as a ``diagnostic_msgs/DiagnosticArray``;
- :mod:`teleopnet.ros2.bridge`: ``teleop-ros2``;
- :mod:`teleopnet.ros2.plant_bridge`: ``teleop-ros2 plant``, a ros2_control robot as a site's
  external plant;
- :mod:`teleopnet.ros2.bench_case`: the ROS 2 case of ``teleop bench rt``.

Requires the ``ros2`` extra (``rosbags``, ``xxhash``); nothing of the sites imports this package.
User documentation: ``docs/ros2.md``.
"""
