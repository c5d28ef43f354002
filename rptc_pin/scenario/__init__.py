"""From a config to results: the validated config (:mod:`.config`), command-line overrides, the starter config,
the desired trajectories, the runner (:mod:`.runner`: config → robot → model pair → bounds → controller →
simulate → log → metrics) and the result folders (:mod:`.outdir`).

The subpackage imports nothing here: modules are imported where they are used.
"""
