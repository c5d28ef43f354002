"""The closed loop: :func:`~rptc_pin.sim.simulate.simulate` (the entry point), the one loop (:mod:`.loop`), the
sensors between plant and law (:mod:`.sensors`) and the log (:mod:`.log`).

The subpackage imports nothing here: modules are imported where they are used.
"""
