"""choreographer_sim: a stand-in for Astrobee's mobility stack around the planner_scp planner.

Logic without ROS, at the top: codes (motion result codes, flight modes), motion (the choreographer's
parameters and rules), zones, validation (a segment against zones and limits), trapezoidal (Astrobee's
baseline planner), simulator (the 6-DOF plant, tracking controller and localization model), bag
(rosbag2/MCAP writing and repair), mission_file (scripted sessions), analysis/ (bags -> tables, figures,
report), cli (the ``analyze`` and ``mission`` subcommands of ``planner-scp``, an entry point).

The nodes, in :mod:`choreographer_sim.ros`: choreographer, trapezoidal_node, sim_node, recorder, and
the one-process system (system, main, mission: the only modules that run the planner node). They take
topic names, QoS and codes from :mod:`planner_scp.ros.interface` and :mod:`planner_scp.ros.qos`. The
dependency runs choreographer_sim -> planner_scp, never back.
"""
