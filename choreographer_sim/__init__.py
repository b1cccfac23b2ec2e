"""choreographer_sim: a stand-in for Astrobee's mobility stack around the planner_scp planner.

* :mod:`choreographer_sim.choreographer` - the choreographer node (motion goals, planner registry,
  timeouts, parameter push, validation, execution, tolerance checks, replanning);
* :mod:`choreographer_sim.trapezoidal` / :mod:`choreographer_sim.trapezoidal_node` - Astrobee's
  baseline trapezoidal planner, registered as the second planner ``trapezoidal``;
* :mod:`choreographer_sim.simulator` / :mod:`choreographer_sim.sim_node` - the 6-DOF plant,
  tracking controller and localization model, and the node that publishes their topics;
* :mod:`choreographer_sim.bag` / :mod:`choreographer_sim.recorder` - rosbag2/MCAP logging of every run;
* :mod:`choreographer_sim.system` / :mod:`choreographer_sim.main` - everything in one process.

The ROS-free modules (codes, zones, validation, trapezoidal, simulator, bag, motion) import no
ROS package; the dependency runs choreographer_sim -> planner_scp, never back.
"""
