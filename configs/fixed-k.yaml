# The default pipeline with a fixed number of parts: set k here, or with
# `meshseg segment MESH --k 6` (which sets merge.k in any merging config).
# The over-segmentation is merged down to exactly k parts, least salient
# boundary first, with the default's salience (its line-of-sight term and the
# threshold, 7, past which the order keeps the parts large for their count);
# on the Princeton benchmark with each mesh's most common human count the
# default scores 1-RI 0.092 in-sample (0.093 held out), against 0.195 for the
# paper's method at that k (`-c paper --k N`) and 0.134 for its K-means with
# eta 0.02.
seed: 0
# as in the default: three runs on working meshes of 2800-3200 faces, the medoid kept
ensemble: {vary: simplify.target_faces, values: [3000, 2800, 3200], through: project, agree: 0.005}
stages:
  - simplify: {target_faces: 4000, prestep: 5.0, prestep_backend: meshoptimizer, prestep_sloppy: 10.0}  # two steps above 200k faces
  - distance: {delta: 0.03, eta: 0.02}
  - affinity: {kernel: laplace}
  - embed: {k: 30}                       # over-segmentation
  - seed
  - kmeans
  - merge: {k: 6, threshold: 7.0, thickness: 6.0, cut: 3.0, visibility: 16.0, size_area: 0.05, size_power: 0.5, min_area: 0.005}
  - project: {eta: 0.02}
