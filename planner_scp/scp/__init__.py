"""The solver: GuSTO's sequential convex programming over OSQP subproblems.

config (GustoConfig, composed of the SCP, OSQP and warm-start parts), linearization (the reference's
discrete Jacobians and keep-out planes), gusto (Algorithm 1: :func:`~planner_scp.scp.gusto.plan`) and
qp/ (the subproblem). Imports core and guesses (to resolve the initial guess by kind), nothing above.
"""
