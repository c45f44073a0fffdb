# Large meshes (hundreds of thousands to millions of faces), when parts are too
# small to survive simplification to a few thousand faces (fingers on a whole
# body, thin handles).
#
# The dense path holds several faces x faces matrices (17k faces = 1.2 GB
# each in float32), so it runs on at most a few thousand faces. Here the working mesh is
# 20000 faces and the embedding comes from Nystrom's landmark approximation,
# whose memory grows as faces x landmarks. The over-segmentation is merged into
# parts with the default config's weights before its raised stop beside sharp
# creases (merge.relative) and its line-of-sight term (merge.visibility, with its
# threshold of 7.0), both measured on 4000 working faces only, and the
# boundaries are refined on the full mesh's own creases. docs/large-meshes.md
# ("The two paths compared") compares the paths.
seed: 0
stages:
  # fast-simplification; inputs above 200k faces in two steps (to 100k, then 20k)
  - simplify: {target_faces: 20000, prestep: 5.0, prestep_backend: meshoptimizer, prestep_sloppy: 10.0}
  # Nystrom: distances from 400 landmark faces only, eigenvectors extended to
  # all faces; 30 of them for the over-segmentation. delta/eta/kernel as in the
  # default's distance and affinity stages.
  - embed: {method: nystrom, landmarks: 400, k: 30, delta: 0.03, eta: 0.02, kernel: laplace}
  - seed
  - kmeans
  # the default config's merge before the raised stop and the line-of-sight term
  # (chosen by cross-validation on the dense path)
  - merge: {threshold: 4.0, thickness: 6.0, cut: 3.0, size_area: 0.05, size_power: 0.5, min_area: 0.005}
  # nearest-face labels on the full mesh, then a minimum cut in a band around
  # each boundary on the full mesh's angular distance (Katz & Tal's fuzzy cut)
  - project: {refine: mincut, eta: 0.02}
