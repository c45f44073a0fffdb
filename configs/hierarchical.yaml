# Hierarchical segmentation: the default pipeline gives level 1 (the parts a
# person draws, k chosen automatically); every part is then segmented again
# as a mesh of its own by the sub-pipeline under `recurse`, which splits it
# only at its own salient creases and changes of thickness, down to max_depth.
# Outputs: <stem>.seg (leaves), <stem>.level<d>.seg/.ply per level and
# <stem>.tree.json (browse it with `meshseg tree <stem>.tree.json`).
seed: 0
# as in the default: three runs on working meshes of 2800-3200 faces, the medoid kept
ensemble: {vary: simplify.target_faces, values: [3000, 2800, 3200], through: project, agree: 0.005}
stages:
  - simplify: {target_faces: 4000, prestep: 5.0, prestep_backend: meshoptimizer, prestep_sloppy: 10.0}  # two steps above 200k faces
  - distance: {delta: 0.03, eta: 0.02}
  - affinity: {kernel: laplace}
  - embed: {k: 30}
  - seed
  - kmeans
  - merge: {threshold: 7.0, relative: 0.25, threshold_max: 12.0, thickness: 6.0, cut: 3.0, visibility: 16.0, size_area: 0.05, size_power: 0.5, min_area: 0.005}
  - project: {eta: 0.02}
  - recurse:
      max_depth: 3          # level 1 = the parts above, levels 2-3 = parts within parts
      min_faces: 200        # parts with fewer faces are leaves
      min_area: 0.01        # ... and so are those under 1% of the surface
      min_contrast: 0.0     # the merge stage's threshold decides whether a part splits
      eta: 0.02             # cut contrast (reported in the tree) with distance's eta
      stages:               # run on each part as a mesh of its own
        - simplify: {target_faces: 2000}
        - distance: {delta: 0.03, eta: 0.02}
        - affinity: {kernel: laplace}
        - embed: {k: 10}
        - seed
        - kmeans
        # within a part every piece is measured against that part (its mean
        # concavity, its area): threshold 6 (the top level's 7 also holds its
        # line-of-sight term, left out here), and pieces under 5% of the part
        # merge away first
        - merge: {threshold: 6.0, thickness: 6.0, cut: 3.0, size_area: 0.05, size_power: 0.5, min_area: 0.05}
        - project: {eta: 0.02}
