# Hierarchical segmentation of large meshes (hundreds of thousands of faces):
# the default pipeline at the top level, then every big part simplified again
# and split with the merge stage, with the boundaries refined on the full
# mesh's creases at each level (as configs/hierarchical.yaml, with the floors
# of large meshes: parts under 2000 faces or 2% of the area are leaves).
seed: 0
stages:
  - simplify: {target_faces: 4000, prestep: 5.0, prestep_backend: meshoptimizer, prestep_sloppy: 10.0}
  - distance: {delta: 0.03, eta: 0.02}
  - affinity: {kernel: laplace}
  - embed: {k: 30}
  - seed
  - kmeans
  - merge: {threshold: 7.0, relative: 0.25, threshold_max: 12.0, thickness: 6.0, cut: 3.0, visibility: 16.0, size_area: 0.05, size_power: 0.5, min_area: 0.005}
  - project: {refine: mincut, eta: 0.02}
  - recurse:
      max_depth: 3
      min_faces: 2000       # large meshes: small parts are not worth splitting
      min_area: 0.02
      min_contrast: 0.0     # the merge stage's threshold decides
      eta: 0.02             # cut contrast with distance's eta
      stages:
        - simplify: {target_faces: 3000, prestep: 5.0, prestep_backend: meshoptimizer, prestep_sloppy: 10.0}  # each large part
        - distance: {delta: 0.03, eta: 0.02}
        - affinity: {kernel: laplace}
        - embed: {k: 10}
        - seed
        - kmeans
        - merge: {threshold: 6.0, thickness: 6.0, cut: 3.0, size_area: 0.05, size_power: 0.5, min_area: 0.05}
        - project: {refine: mincut, eta: 0.02}
