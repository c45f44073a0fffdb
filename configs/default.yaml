# meshseg default pipeline: Liu & Zhang (2004) spectral segmentation with the
# paper's parameters and an automatically chosen number of segments.
#
# The dense matrices of the method grow as faces^2, so a mesh above a few
# thousand faces is segmented on a simplified copy and the labels are carried
# back to every face of the full mesh by the final `project` stage.
seed: 0                      # controls every random choice of the run
stages:
  # Quadric edge-collapse decimation; a mesh already under the target passes
  # through untouched. 4000 working faces take about a second end to end.
  - simplify: {target_faces: 4000}
  # Katz & Tal's face distance on the dual graph: delta balances geodesic
  # against angular distance (paper: 0.01-0.05); eta < 1 discounts convex
  # creases so concave ones separate parts (paper: 0.1-0.2).
  - distance: {delta: 0.03, eta: 0.15}
  # W = kernel(distance), sigma = the mean distance. The paper prints
  # exp(-d / (2 sigma^2)) ("literal"); that kernel depends on the scale of the
  # distances and is nearly flat on real meshes (W in [0.96, 1] when the mean
  # distance is ~30). Measured on the Princeton subset (38 meshes, k from the
  # model, 4000 working faces), 1 - Rand index: laplace exp(-d / sigma) 0.187,
  # gaussian exp(-d^2 / (2 sigma^2)) 0.188, literal 0.196. Laplace also seeds
  # the synthetic test shapes correctly where gaussian's short tails do not.
  - affinity: {kernel: laplace, sigma: mean}
  # Leading eigenvectors of D^-1/2 W D^-1/2, rows normalized to unit length.
  # k: auto picks the number of segments by the paper's min-max heuristic.
  - embed: {k: auto, k_max: 10, jump: 3.0}
  # Min-max seeds on the association matrix, then K-means from them.
  - seed
  - kmeans
  # Give every face of the full mesh the label of its nearest working face.
  - project
