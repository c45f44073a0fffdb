# Hierarchical segmentation of large meshes (hundreds of thousands of faces):
# simplify at the top level and again within every big segment, with the
# boundaries refined on the full mesh's creases at each level.
# eta 0.02: a small eta lets only concave creases separate faces; it scored best on
# the Princeton benchmark with K-means at the model's k (1-RI 0.141 vs 0.187 at the paper's 0.15)
seed: 0
stages:
  - simplify: {target_faces: 4000}
  - distance: {delta: 0.03, eta: 0.02}
  - affinity: {kernel: laplace}
  - embed: {k: auto}
  - seed
  - kmeans
  - project: {refine: mincut}
  - recurse:
      max_depth: 3
      min_faces: 2000       # large meshes: small segments are not worth splitting
      min_area: 0.02
      min_contrast: 1.5
      stages:
        - simplify: {target_faces: 3000}   # each segment re-simplified when large
        - distance: {delta: 0.03, eta: 0.02}
        - affinity: {kernel: laplace}
        - embed: {k: auto, k_min: 1, jump: 1.5}
        - seed
        - kmeans
        - project: {refine: mincut}
