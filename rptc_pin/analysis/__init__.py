"""What is made of logs: metrics and the one verdict rule (:mod:`.metrics`), figures (:mod:`.plots`), report.md
(:mod:`.report`) and the engine cross-check (:mod:`.crosscheck`).

The subpackage imports nothing here: modules are imported where they are used.
"""
