"""The control laws on Python floats, as written before they were compiled: the oracles that
tests/test_kernels.py holds every compiled kernel to.  Only the laws: parameters, gains and
their checks are the package's.  Not part of the package; never imported by it.
"""
