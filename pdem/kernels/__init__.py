"""Numba kernels: plain arrays in, arrays out; no MPI, no I/O."""
