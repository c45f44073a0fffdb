"""Algorithms the stages are built on.

Shortest paths, kernels, spectral tools, boundary refinement, Nystrom, merging.
"""
