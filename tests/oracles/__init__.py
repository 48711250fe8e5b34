"""The control laws as they were written before they were compiled (pure Python floats).

Kept as oracles: tests/test_kernels.py holds every compiled kernel (and its facade)
to these implementations.  Not part of the package; never imported by it.
"""
