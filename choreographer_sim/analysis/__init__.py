"""Post-flight analysis from the bags alone: Table I, iteration and paired figures, trajectory
figures, tracking summary and one self-contained HTML report (``planner-scp analyze``)."""
