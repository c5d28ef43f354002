"""``rptc-pin tune``: a run's parameters found by an Optuna study of batched Monte Carlo sweeps.

One concern a module, in the order of the data flow:

* :mod:`.space`: the search space (the law's ``Params.tunable``, ``[tune]``, ``--space``);
* :mod:`.objective`: the metrics, their aggregates over samples, the feasibility constraints;
* :mod:`.evaluate`: one trial's samples through the sweep engine (:mod:`rptc_pin.sweeps`);
* :mod:`.study`: ``tune()`` itself: the study, its database, resuming, pruning, held-out samples;
* :mod:`.outputs` and :mod:`.figures`: tune.json, tuned.toml, report.md and the figures;
* :mod:`.commands`: the command line.

Optuna is imported only when a study runs (``pip install rptc-pin[tune]``).
"""
