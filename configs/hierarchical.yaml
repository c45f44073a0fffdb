# Hierarchical segmentation: the default pipeline, then every segment is
# segmented again by the sub-pipeline under `recurse`, giving a segment tree.
# Outputs: <stem>.seg (leaves), <stem>.level<d>.seg/.ply per level and
# <stem>.tree.json (browse it with `meshseg tree <stem>.tree.json`).
# eta 0.02: the value tuned on the benchmark (configs/tuned.yaml says why)
seed: 0
stages:
  - simplify: {target_faces: 4000}
  - distance: {delta: 0.03, eta: 0.02}
  - affinity: {kernel: laplace}
  - embed: {k: auto}
  - seed
  - kmeans
  - project
  - recurse:
      max_depth: 2          # level 1 = the segments above, level 2 = their parts
      min_faces: 200        # segments with fewer faces are leaves
      min_area: 0.01        # ... and so are those under 1% of the surface
      min_contrast: 1.5     # reject splits whose cut is not along sharper creases
      stages:               # run on each segment as a mesh of its own
        - simplify: {target_faces: 2000}
        - distance: {delta: 0.03, eta: 0.02}
        - affinity: {kernel: laplace}
        - embed: {k: auto, k_min: 1, jump: 1.5}  # k_min 1: "one part" is a valid answer
        - seed
        - kmeans
        - project
