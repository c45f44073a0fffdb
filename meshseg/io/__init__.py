"""Files: reading meshes, .seg labels, a run's outputs, atomic writes."""
