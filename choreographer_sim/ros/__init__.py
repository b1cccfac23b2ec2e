"""choreographer_sim's ROS 2 nodes and the one-process system that runs them with the planner node."""
