"""GuSTO's convex subproblem as one OSQP problem whose sparsity never changes, one job per module.

layout (index layout and sparsity pattern, shared read-only per N, obstacle count and planarity),
assembly (the values of A, l, u, P, q; the fixed polytopes are core.polytopes), workspace (OSQP's
workspace, its status and timing), duals (multiplier estimates), kkt (bordered KKT solves),
newton_start (the QP's solution by dual active-set steps, ADMM's start), residual (how far a start is from
the QP's KKT conditions, in OSQP's terms), subproblem (ConvexSubproblem: one plan's QP and its starts).
"""
