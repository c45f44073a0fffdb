"""Katz & Tal's defaults for the distance between adjacent faces, in one place.

Katz & Tal 2003 ("Hierarchical mesh decomposition using fuzzy clustering and
cuts") weigh each dual edge by ``delta * geod / mean(geod) + (1 - delta) *
ang / mean(ang)``, where the angular distance ``ang`` is ``eta * (1 - cos a)``
on convex edges and ``1 - cos a`` on concave ones. The formula itself is
:meth:`meshseg.mesh.geometry.DualGraph.katz_tal_weights` (angular part:
:meth:`~meshseg.mesh.geometry.DualGraph.angular`); every stage and algorithm
that measures it takes its defaults from here.
"""

from __future__ import annotations

#: Weight of the geodesic term (paper: 0.01-0.05); ``1 - DELTA`` weighs the angular term.
DELTA = 0.03
#: Factor on the angular distance of convex edges (paper: 0.1-0.2); smaller values
#: make concave creases count for more.
ETA = 0.15
