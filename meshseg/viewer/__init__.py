"""A self-contained browser viewer of segmentations (``meshseg view``, ``--html``).

:mod:`meshseg.viewer.model` computes what a page shows (principal-axes frame,
display mesh, segment table with boundary lengths, tree levels, charts),
:mod:`meshseg.viewer.page` puts it with the vendored three.js into one HTML
file, :mod:`meshseg.viewer.sources` builds pages from a run's report or a mesh
and ``.seg`` files, and :mod:`meshseg.viewer.benchmark` the benchmark's
``index.html``. Nothing else in meshseg imports this package at start-up.
"""
