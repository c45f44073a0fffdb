# Liu & Zhang (2004) exactly as the paper describes it, for comparison:
#   - Katz & Tal distances with delta 0.03 and eta 0.15 (paper: delta 0.01-0.05,
#     eta 0.1-0.2, "to exemplify the minima rule");
#   - the Gaussian affinity as printed, W = exp(-dist / (2 sigma^2)), with
#     sigma the mean distance ("literal");
#   - the k leading eigenvectors of N = D^-1/2 W D^-1/2, rows normalized;
#   - K-means from min-max seeds on the association matrix;
#   - k chosen by the paper's min-max rule on the affinity matrix;
#   - large meshes clustered on a simplified copy and the labels propagated
#     to the full mesh (section 1: "performing clustering on a simplified mesh
#     and propagating the result to the full model"), with no boundary
#     refinement, which the paper does not do.
# The shipped default scores far better on the Princeton benchmark (README).
seed: 0
stages:
  - simplify: {target_faces: 4000}
  - distance: {delta: 0.03, eta: 0.15}
  - affinity: {kernel: literal, sigma: mean}
  - embed: {k: auto, k_max: 10, jump: 3.0}
  - seed
  - kmeans
  - project: {refine: none}
