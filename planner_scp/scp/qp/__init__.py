"""GuSTO's convex subproblem as one OSQP problem whose sparsity never changes, one job per module.

polytopes (the fixed goal and norm polytopes), layout (index layout and sparsity pattern, shared
read-only per N and obstacle count), assembly (the values of A, l, u, P, q), workspace (OSQP's
workspace, its status and timing), duals (multiplier estimates), kkt (bordered KKT solves),
equality_start (the first QP's primal-dual start), subproblem (ConvexSubproblem: one plan's QP).
"""
