"""Reading the files a user writes or the package ships: problem, environment and solution files.

resources (where config/ and the models live), yaml_load (YAML 1.2 floats), mapping (a file's top-level
mapping with one-line errors), environment, problem_file (which validates a ``solver:`` section
against :class:`~planner_scp.scp.config.GustoConfig`), solution. Imports core (and the solver's
configuration), nothing above.
"""
