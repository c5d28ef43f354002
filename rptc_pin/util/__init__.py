"""Helpers with no concept of their own: JSON of numpy values, compiled entry points of numba kernels, size
budgets.

The subpackage imports nothing here: modules are imported where they are used.
"""
