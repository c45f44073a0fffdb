# Large meshes (hundreds of thousands to millions of faces) at full quality.
#
# The dense path holds several faces x faces matrices (17k faces = 2.3 GB
# each), so it runs on at most a few thousand faces. Here the working mesh is
# larger and the embedding comes from Nystrom's landmark approximation, whose
# memory grows as faces x landmarks; the boundaries are then refined on the
# full mesh's own creases. See the README's "Large meshes" table for times and
# scores against the default (simplify to 4000 + dense) path.
# eta 0.02: a small eta lets only concave creases separate faces; it scored best on
# the Princeton benchmark with K-means at the model's k (1-RI 0.141 vs 0.187 at the paper's 0.15)
seed: 0
stages:
  # fast-simplification: ~2 s for 1M faces (pymeshlab is ~15x slower)
  - simplify: {target_faces: 20000}
  # Nystrom: distances from 400 landmark faces only, eigenvectors extended to
  # all faces; delta/eta/kernel as in the dense path's distance and affinity.
  - embed: {method: nystrom, landmarks: 400, k: auto, delta: 0.03, eta: 0.02, kernel: laplace}
  - seed
  - kmeans
  # nearest-face labels on the full mesh, then a minimum cut in a band around
  # each boundary on the full mesh's angular distance (Katz & Tal's fuzzy cut)
  - project: {refine: mincut}
