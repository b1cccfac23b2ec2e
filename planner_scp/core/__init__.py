"""The planning problem and what a plan returns: numpy/scipy only, no solver, ROS or torch.

errors (ProblemError and field checks), quaternion, problem (the immutable PlanProblem and its parts),
dynamics (f, Jacobians, RK4 discretisation), collision (keep-out linearisation), trajectory, segment
(the setpoint form the node publishes), result (PlanResult and its solution file), feasibility (the
independent check), scaling (the QP's variable units), atomic (crash-safe file writes).
Nothing here imports another planner_scp room.
"""
