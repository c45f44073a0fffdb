# The paper's method with a fixed number of segments: set k here, or with
# `meshseg segment MESH -c fixed-k --k 6` / `--set embed.k=6`.
seed: 0
stages:
  - simplify: {target_faces: 4000}      # segment large meshes on a simplified copy
  - distance: {delta: 0.03, eta: 0.15}  # Katz & Tal distance, the paper's parameters
  - affinity: {kernel: laplace}         # exp(-d / mean d): best measured kernel
  - embed: {k: 6}                       # k eigenvectors = k segments
  - seed                                # min-max seeds on the association matrix
  - kmeans
  - project                             # labels back onto the full mesh
