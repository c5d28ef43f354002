"""What a robust law is designed from: the sampled bounds γ1, γ2 of M⁻¹ (:mod:`.bounds`, eqs. (14)–(17)) and
the model-mismatch bounds of the acceleration-level RPTC (:mod:`.mismatch`).

The subpackage imports nothing here: modules are imported where they are used.
"""
