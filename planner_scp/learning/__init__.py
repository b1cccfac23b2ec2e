"""Learned warm starts: problem sampler, dataset generation, polynomial targets, MLP, training, evaluation.

One module per job (the paper's Algorithm 2 and Table I):

* :mod:`~planner_scp.learning.sampler`   seeded problems with the paper's distributions and category labels;
* :mod:`~planner_scp.learning.dataset`   cold GuSTO solves in atomic npz shards + manifest (loky or Dask), resumable;
* :mod:`~planner_scp.learning.parallel`  the local/Dask task runner both dataset and evaluation use;
* :mod:`~planner_scp.learning.features`  the 20-number network input and the no-obstacle sentinel;
* :mod:`~planner_scp.learning.targets`   time-normalised target units and the analytic rest-to-rest prior;
* :mod:`~planner_scp.learning.polyfit`   cubic fits in normalised time (76 coefficients), evaluation on any grid;
* :mod:`~planner_scp.learning.model`     the 20-256-512-256-76 MLP, its normalisation and its files;
* :mod:`~planner_scp.learning.set_model` the obstacle-set model (attention over any number of boxes, ``nn_set``);
* :mod:`~planner_scp.learning.train`     MSE/Adam training with a seeded split and early stopping;
* :mod:`~planner_scp.learning.warm_start` the ``nn`` initial guess (shipped model, any N and horizon);
* :mod:`~planner_scp.learning.evaluate`  paired cold/warm/oracle evaluation, statistics, Markdown;
* :mod:`~planner_scp.learning.cli`       ``planner-scp dataset | train | evaluate``.

Nothing here is imported by the solver core; ``planner_scp.guesses`` imports ``warm_start``
only when the ``nn`` guess is first asked for.
"""
