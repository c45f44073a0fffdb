# meshseg default pipeline: Liu & Zhang's spectral clustering into more segments
# than anyone would draw, then merged along the minima rule into the parts a
# person sees, with the number of parts chosen automatically.
#
# Every value below was chosen by 2-fold cross-validation on 152 meshes of the
# Princeton Segmentation Benchmark (README: "Quality"); `configs/paper.yaml` is
# the paper's method as published.
seed: 0                      # controls every random choice of the run
# Three runs, on working meshes of 2800, 3000 and 3200 faces, and the one that agrees best
# with the other two is kept (the medoid by 1-RI). One working mesh or another changes a
# mesh's 1-RI by 0.03 at random; the medoid rejects the unlucky run: 1-RI 0.1050 for one
# run at these sizes, 0.1013 for three (mean over every choice of sizes; k from the model
# 0.0996 -> 0.0963), at three times the work. Inputs above 200k faces run once, at the
# simplify stage's own 4000 faces. `--set simplify.target_faces=N` runs N alone,
# `--set ensemble=null` the single 4000-face run (README: "Quality").
ensemble:
  vary: simplify.target_faces
  values: [3000, 2800, 3200]
  through: project
  max_faces: 200000
  # When the first two runs' labels differ by at most this 1-RI, the third is not run and the
  # first is kept: the third could only have won by lying within 0.005 of both, so no mesh's
  # score moves by more (about a third of the benchmark's meshes stop after two runs).
  agree: 0.005
  # The first two runs always happen, so the second runs in a forked process beside the first
  # when a CPU is free (not inside the benchmark's or a batch's workers, nor under 1000 faces);
  # the labels are the same either way. `ensemble.jobs=1` runs them in turn.
  jobs: auto
stages:
  # The dense matrices of the method grow as faces^2: a mesh above 4000 faces
  # is segmented on a simplified copy and `project` carries the labels back.
  # Inputs above 200k faces are decimated in two steps: to 20k faces by
  # meshoptimizer (one pass, ~5x faster than fast-simplification at 3.2M
  # faces), then to 4000 by fast-simplification; every benchmark mesh is
  # below that (meshoptimizer all the way to 4000 scores worse: 1-RI 0.122).
  # Above 200k faces meshoptimizer first clusters the mesh on a grid to 200k
  # (prestep_sloppy x 20k; 0.6 s at 3.2M against 7 s of edge collapses),
  # which scores alike on the benchmark subdivided 16x (README: Speed).
  - simplify:
      target_faces: 4000
      prestep: 5.0
      prestep_faces: 200000
      prestep_backend: meshoptimizer
      prestep_sloppy: 10.0
  # Katz & Tal's face distance on the dual graph. delta weighs geodesic
  # against angular distance; eta 0.02 (paper: 0.1-0.2) lets only concave
  # creases separate faces, so sharp convex rims do not cut parts in two.
  - distance: {delta: 0.03, eta: 0.02}
  # W = exp(-d / sigma), sigma = the mean distance (the paper prints
  # exp(-d / (2 sigma^2)), which is nearly flat on real meshes).
  - affinity: {kernel: laplace, sigma: mean}
  # 30 leading eigenvectors of D^-1/2 W D^-1/2, rows on the unit sphere:
  # an over-segmentation whose boundaries include the true part boundaries.
  - embed: {k: 30}
  # Min-max seeds on the association matrix, then K-means from them.
  - seed
  - kmeans
  # Merge adjacent pieces, least salient boundary first: salience is the
  # boundary's concavity over the mesh's mean, plus the log thickness ratio
  # of the two pieces (x6), plus how much the smaller piece hangs on a short
  # cut (x3), plus how much less the two pieces see each other through the
  # inside than the less convex one sees itself (x16: a finger hides from the
  # palm, two slabs of a leg or of a bending tentacle do not), lowered for
  # pieces under 5% of the area. Merging stops at the first boundary more
  # salient than 7 (k: auto); `--k N` merges to N parts. 2-fold CV of the
  # visibility weight and the threshold together (the folds chose 16 / 8.0 and
  # 16 / 7.0): 1-RI 0.0988 -> 0.0925 in-sample, each person's count 0.091 ->
  # 0.086 (README: Quality).
  # On a mesh whose parts meet at sharp creases the stop is raised to a quarter
  # of its most salient boundary (at most 12): beside creases of salience 30, a
  # boundary of 8 is a soft one (a thin limb sliced across, a vase's rim) and is
  # merged (chosen by 2-fold CV before the visibility term).
  - merge:
      k: auto
      threshold: 7.0
      relative: 0.25
      threshold_max: 12.0
      thickness: 6.0
      cut: 3.0
      visibility: 16.0
      size_area: 0.05
      size_power: 0.5
      min_area: 0.005
      # Once every boundary left is above the threshold (7), pieces under
      # max(5 %, 0.8 / parts left) of the area count as small, so the tree's coarse cuts
      # (Result.at, --k below that count) keep the parts that are large for their count: the
      # cow at 3 parts is head, body and tail, not body, tail and a horn. Chosen by 2-fold CV
      # on each person's count. Where the stop is raised (relative) the automatic count is a
      # cut of this same tree, so Result.at(n) and --k n agree (before the visibility term, 1
      # benchmark mesh of 152 got other automatic labels than without size_count). 1.2 and
      # 1.6 were tried again with an earlier form of the visibility term (weight 7,
      # threshold 6): each person's count 0.0878 -> 0.0885 and 0.0889.
      size_count: 0.8
  # Every face of the full mesh takes the label of its nearest working face,
  # then each boundary settles on the cheapest cut nearby (minimum cut), its
  # costs with distance's eta (cross-validated: 0.02-0.4 score alike). A
  # boundary that lies on no crease (its cut no cheaper than 0.1 x its band's
  # median edge) is cut again in a band twice as wide, without the pull to the
  # projected boundary, up to 3 times: it slides to the shortest loop nearby
  # instead of keeping the working mesh's teeth (2-fold CV: 1-RI 0.105 -> 0.102).
  - project: {eta: 0.02, free_band: 2.0, crease_ratio: 0.1, free_passes: 3}
