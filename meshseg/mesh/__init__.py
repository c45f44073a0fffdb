"""Mesh geometry and repair: the dual graph, the input check."""
