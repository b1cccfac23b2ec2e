"""The ROS 2 adapter: the only room that uses rclpy, over the ROS-free planner.

interface (names, topics, result codes, goal ids; no ROS), qos (the topics' QoS profiles), params (the
parameter schema, the source of config/planner_scp.yaml; no ROS), requests (goal checks and the problem
a goal becomes; no ROS), guess_policy (the learned guesses with a cold fallback), convert (messages <->
core objects), env (loopback-only DDS), runtime (nodes spinning in a background thread), node (the
``planner_scp`` node).
"""
