"""Initial guesses for GuSTO's first linearisation.

cold (the straight line), geometric (a collision-free path), auto (the best-scoring candidate),
registry (kinds and ``auto`` candidates other rooms add through the ``planner_scp.guesses`` entry
points), resolve (a kind, trajectory or provider -> the reference to start from). Imports core only;
never the learning room, which registers itself.
"""
