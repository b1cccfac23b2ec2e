"""Learned warm starts: what runs at plan time apart from the offline pipeline that produces the models.

* :mod:`~planner_scp.learning.guesses` registers ``nn``, ``nn_set`` and ``auto``'s learned candidate into
  :mod:`planner_scp.guesses.registry` (the ``planner_scp.guesses`` entry point; the core never imports
  this package);
* :mod:`~planner_scp.learning.runtime`: features (the 20-number input), targets (time-normalised units
  and the analytic prior), polyfit (cubics in normalised time), model (the paper's MLP), set_model (the
  obstacle-set model), model_files and loader (the model files, either architecture), ood (the input's
  out-of-distribution detector), warm_start (prediction replayed on the plan's own grid);
* :mod:`~planner_scp.learning.offline`: sampler (seeded problems by category), dataset (cold solves in
  resumable npz shards), parallel (local/Dask runner), train, evaluate (the paper's Table I), ood_fit,
  cli (``planner-scp dataset | train | evaluate | ood-fit``).

runtime imports core, files and torch; offline also the solver (scp). Nothing here imports ros.
"""
