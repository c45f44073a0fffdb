# The default pipeline with the plugin stage `merge_small` at the end.
# Needs the plugin installed: pip install examples/meshseg-merge-small
seed: 0
stages:
  - simplify: {target_faces: 4000}
  - distance: {delta: 0.03, eta: 0.15}
  - affinity: {kernel: laplace}
  - embed: {k: 12}              # deliberately too many segments ...
  - seed
  - kmeans
  - project
  - merge_small: {min_area: 0.05}  # ... then merge the small ones away
