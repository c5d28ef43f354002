"""Sweeps: one run of a config from N random initial states, through any executor.

The function is :func:`rptc_pin.sweep` (``rptc_pin.sweeps.sweep.sweep``); this package holds its
parts, one concern each, in the order of the data flow:

* :mod:`.plan`: which run and robot, the initial states (a function of (seed, index) alone),
  the tasks, their chunks and the sweep's fingerprint;
* :mod:`.worker`: what a worker does with a chunk (``run_chunk``) and its start-up in a pool;
* :mod:`.executors`: serially, the local process pool, or a Dask cluster;
* :mod:`.store`: sweep_meta.json and sweep_samples.jsonl, and resuming from them;
* :mod:`.summary`: statistics and the predefined-time verdict, pure functions of the records;
* :mod:`.figures`: the two figures;
* :mod:`.sweep`: ``sweep()`` itself, which reads as those steps.

The package imports nothing here, so that the CLI reads the defaults of :mod:`.plan` without
loading the simulator. (It is ``sweeps``, not ``sweep``: a package named like the
public function ``rptc_pin.sweep`` would shadow it once imported.)
"""
