# fruitpipe configuration: the embedded demo season.
# Point `sessions` at your own sheet (or `snakemake --config sessions=PATH`) to run your scans.
sessions: config/sessions.tsv
seed: 0

# The synthetic strawberry row written by `fruitpipe synth` (only used by the demo sheet).
synth:
  preset: demo        # demo | tiny (docs/synth.md)
  out_dir: results/demo
  family_member: null # a member of the family of seasons (its seed or demo; docs/synth.md); null: the preset's
  family_role: null   # train | tune | test: the role the member is drawn for (needed with family_member)
  overrides: {}       # any preset parameter, e.g. {row_length: 1.0, angular_step_deg: 0.1};
                      # {misalign_translation_m: 0.5, misalign_rotation_deg: 20} misaligns every session

# Session registration (docs/registration.md): align each session onto the reference.
registration:
  reference: first          # first (session by date: no chain) | previous (the preceding session)
  transform: none           # used when the sheet has no `transform` column: none | icp | a matrix file
  voxel_size: auto          # finest ICP scale (m); auto: coarse voxel / 8, at least the point spacing
  coarse_voxel_size: auto   # FPFH + RANSAC scale and first ICP scale (m); auto: thinnest extent / 8
  fruit_clearance: auto     # static structure = points this far from annotated fruit (m); auto: coarse voxel
  coarse: auto              # auto (RANSAC when ICP alone moves > coarse_voxel_size) | always | never
  method: point_to_plane    # point_to_plane | colored (coloured ICP for the finest scale)
  max_correspondence: auto  # distance for the reported fitness and inlier RMSE (m); auto: 2 voxels
  min_fitness: 0.8          # a session below this fails
  max_rmse: auto            # (m) a session above this fails (includes ~0.8 voxel of sampling); auto: 1.2 voxels
  ransac_iterations: 200000
  ransac_confidence: 0.9999
  icp_iterations: 60

# Learned re-identification (docs/reid.md, "Learned matcher"): support clouds, encoder input,
# attention matcher and its training on the train/val pairs (seed: the top-level `seed`).
matcher:
  support:
    radius: 0.05          # (m) scan points within this distance of a fruit centre form its support
    voxel_size: 0.002     # (m) voxel of the sparse encoder (chosen by validation mF1, docs/experiments.md)
    max_points: 1024      # seeded random subset of denser supports
  network:
    descriptor_dim: 64    # z, the encoder's last channel count
    model_dim: 512        # transformer width d
    ff_dim: 512           # feed-forward width (paper 1024, reference code 512)
    heads: 8
    dropout: 0.1
    pe_frequencies: 6     # NeRF bands 2^0..2^5 per axis
    pe_scale: 0.05        # (m) offsets are divided by this before encoding
    match_radius: 0.05    # (m) h: farther candidates get probability 0 (the paper's value)
    spatial_prior: true   # fused score: learned logit - beta * (distance / h)^2, beta learned
    fruit_summary: true   # rows also carry size, point count and chromaticity of both fruit (docs/reid.md)
    summary_prior: true   # fused score: - sum_k w_k min((change_k - mu_k)^2, cap_k), fitted on the training pair
    summary_centre: pair  # mu: pair = each pair's own confident mutual nearest neighbours | training
    summary_centre_min_pairs: 8  # fewer confident pairs than this: the training mu
    assignment: optimal   # one-to-one choice: optimal (largest product of probabilities) | greedy (the paper's)
  train:
    steps: 200            # AdamW steps (the CPU preset: minutes on 2 cores)
    lr: 0.0003
    cosine_decay: true    # lr falls along a cosine to 0 by the last step
    weight_decay: 0.01
    injective_weight: 0.08  # lambda_inj of L_row + L_col
    no_match_weight: 0.5    # CE weight of "no match" targets (null = 1; 0.5 won on validation, docs/experiments.md)
    val_fraction: 0.2       # spatial split along the row: last 20 % validate
    window_fruit: 64        # current fruit per step (a window along the row)
    eval_every: 10          # steps between validation mF1 checks (best one is kept)
    self_pairs: 0.5         # share of steps on a self-pair (a scan against itself, moved/grown as observed; docs/reid.md)
  augment:
    rotation_deg: 30.0      # per-axis U(-30, 30) rotation of each support about its centre
    xyz_jitter: 0.001       # (m) per-point noise
    colour_jitter: 0.05     # per-support shift (and half of it per point), RGB in [0, 1]
    light_gain: 0.25        # per session: brightness x U(0.75, 1.25) (scans are lit differently each week)
    light_tint: 0.08        # ... times (1 + N(0, 0.08)) per colour channel
    centre_noise: 0.002     # (m) noise on the centres the matcher sees
    dropout_previous: 0.15  # per step, a rate in U(0, this) of previous fruit is dropped (queries become new)
    dropout_current: 0.75   # ... and of current fruit (their previous fruit stay unmatched, as if picked)

# Re-identification baselines (docs/reid.md): nearest neighbour, Riccardi et al.
baselines:
  nn:
    trials: 60            # Optuna trials for epsilon on the training pair(s); the study is reused
    low: 0.002            # (m) epsilon search range, log scale
    high: 0.2
  riccardi:
    radius: 0.25          # (m) neighbourhood counted in a fruit's descriptor
    n_azimuth: 8          # azimuth slices
    n_elevation: 4        # elevation bands of equal solid angle
    n_shells: 2           # radial shells (1 = angular sectors only)
    gate: 0.10            # (m) largest centre distance a match may span
    tie_weight: 0.001     # cost per gate of centre distance: equal descriptors go to the closest

# Re-identification evaluation (docs/reid.md): what is scored, and how.
reid_eval:
  methods: [nn, riccardi, priors, attention]  # matchers scored (attention: the learned matcher, priors: its fitted priors alone; rules/matcher.smk)
  instances: [ground_truth, minkpanoptic, classical]  # current-side fruit: ground_truth and/or segmenters (minkpanoptic, classical)
  levels: [0.05, 0.10, 0.15, 0.20, 0.25, 0.30]  # IoU thresholds tying predictions to ground truth
  iou_mode: points              # points (exact, per-point labels) | sphere (the reference code's balls)
  min_points: 20                # labelled fruit seen by fewer points are not ground-truth fruit of re-id (0 keeps all)

# Fruit instance segmentation (docs/segmentation.md): a sparse U-Net with semantic and
# offset heads, mean shift on the shifted points, whole rows in stitched tiles.
segment:
  preset: cpu               # cpu (2 CPU cores, a few minutes) | paper (the paper's settings, GPU) | tiny (tests)
  min_thickness: 0.15       # segments flatter than this (smallest / largest spread) are leaf blades, not fruit (0 keeps all)
  max_piece_residual: 0.12  # touching segments on one sphere within this share of its radius are one fruit (0 joins none)
  min_confidence: 0.8       # segments whose points' mean fruit probability is under this are not fruit (0 keeps all)
  self_train: auto          # then fine-tune the segmenter on each scan's own segments and segment it again: auto = when it is the shipped one as it is (models.segmenter pretrained) | true | false
  self_train_epochs: 4      # epochs of that fine-tuning (the preset's length each)
  self_train_lr: 0.0005     # lr0 of that fine-tuning (the preset's train block gives the other knobs)
  presets:
    cpu:
      model:
        voxel_size: 0.005               # (m)
        channels: [16, 16, 32, 48, 64, 64, 48, 32, 32]   # stem, 4 encoder, 4 decoder stages
        offset_channels: [32, 32, 16]   # the offset head's three k3 conv layers
        offset_hidden: 16
        position: voxel                 # the point's place in its voxel, not in the tile (docs/segmentation.md)
      train:
        epochs: 16
        steps_per_epoch: 12
        batch_size: 2                   # crops per step
        lr: 0.005                       # AdamW lr0; lr = lr0 * lr_decay^epoch
        lr_decay: 0.97
        weight_decay: 0.0001
        grad_clip: 1.0                  # gradient-norm clipping
        crop_width: 0.3                 # (m) along the row, as the paper
        val_every: 4                    # epochs between checkpoint selections on val
        ema_decay: 0.98                 # the weights scored and kept: their moving average per step (0: raw)
        loss: {ce: 2.0, lovasz: 10.0, offset: 10.0}      # the paper's weights
        augment: {yaw: true, flip: true, scale: [0.97, 1.03], jitter_sigma: 0.0005, jitter_clip: 0.002,
                  keep: [1.0, 1.0], light_gain: 0.0, light_tint: 0.0}  # thinning and relighting: off (docs/models.md)
      infer:
        tile_width: 0.3                 # (m)
        tile_overlap: 0.1               # (m) keeps fruit up to overlap/2 - seam_margin radius whole
        seam_margin: 0.004              # (m)
        bandwidth_unit: centre_extent   # bandwidths in the row's centre extent (docs/segmentation.md)
        bandwidth: 1.5                  # mean shift, before the grid search on val
        bandwidth_grid: [1, 1.25, 1.5, 1.75, 2, 2.5]
        min_cluster_points: 10
        turns: 2                        # views per tile (0° and 180° about the vertical), averaged
        shifts: 2                       # voxel grids per view (0 and half a voxel along each axis), averaged
    paper:
      model:
        voxel_size: 0.0005
        channels: [32, 32, 64, 128, 256, 256, 128, 96, 96]
        offset_channels: [96, 64, 32]
        offset_hidden: 32
        position: tile                  # the tile-centred xyz, as the reference
      train:                            # the reference's MAX_EPOCH 100, BATCH_SIZE 2, LR 0.02
        epochs: 100
        steps_per_epoch: 200
        batch_size: 2
        lr: 0.02
        lr_decay: 0.97
        weight_decay: 0.0001
        grad_clip: 1.0
        crop_width: 0.3
        val_every: 5
        ema_decay: 0                    # the reference keeps the raw weights
        loss: {ce: 2.0, lovasz: 10.0, offset: 10.0}
        augment: {yaw: true, flip: true, scale: [0.97, 1.03], jitter_sigma: 0.0005, jitter_clip: 0.002,
                  keep: [1.0, 1.0], light_gain: 0.0, light_tint: 0.0}  # the paper's: all points, their own light
      infer:
        tile_width: 0.3
        tile_overlap: 0.1
        seam_margin: 0.002
        bandwidth_unit: m
        bandwidth: 0.01                 # (m) the reference's bandwidth
        bandwidth_grid: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03]
        min_cluster_points: 5           # the reference's MIN_CLUSTER
        turns: 1                        # the network once per tile, as the reference
        shifts: 1                       # one voxel grid, as the reference
    tiny:                               # for workflow tests: seconds, not a useful model
      model: {voxel_size: 0.01, channels: [8, 8, 8, 8, 8, 8, 8, 8, 8], offset_channels: [8], offset_hidden: 8}
      train: {epochs: 1, steps_per_epoch: 2, batch_size: 1, lr: 0.002, val_every: 1, ema_decay: 0}
      infer: {bandwidth_unit: m, bandwidth: 0.015, bandwidth_grid: [0.01, 0.02]}
  classical:                # the baseline: colour/geometry rules + DBSCAN, tuned on val by Optuna
    voxel_size: 0.004       # (m) features and clustering run on voxels
    neighbours: 24          # voxels in a surface-variation neighbourhood
    n_trials: 60
  evaluate:
    min_points: 20          # unmatched segments smaller than this are neither FP nor FN

# Season-long tracks and growth tables (results/growth/), inspection clouds, track scores.
growth:
  method: attention       # matcher whose links make the tracks (nn | riccardi | priors | attention)
  instances: minkpanoptic # fruit source: a segmenter's name, or ground_truth
  max_gap: 1              # sessions a fruit may be missed and keep its track
  gap_distance: 0.03      # metres a re-found fruit may lie from its track's last centre
  tracking_tau: 0.5       # point IoU tying a predicted fruit to a GT fruit when scoring tracks

# The figures of `snakemake --report results/report.html` (docs/report.md).
report:
  protocol: reference       # re-identification protocol of the radar (reference | strict)
  protocols: [reference, strict]  # one panel each in the mF1-by-level plot
  match_methods: null       # methods with match pictures; null = reid_eval.methods
  match_instances: null     # instance sources with match pictures; null = reid_eval.instances
  growth_tracks: 12         # tracks drawn in the growth curves (a seeded sample, longest first)
  section_start: null       # (m) x where the match pictures' row section starts; null = the row's start
  section_length: 1.0       # (m) length of that section; 0 = the whole row
  match_level: 0.10         # IoU tying predicted fruit to ground truth in the match pictures
  max_points: 150000        # scan points drawn at most under a match picture

# Which model each stage uses (docs/models.md): auto | pretrained | finetune | train | a file.
# auto: finetune the shipped model when the sheet has the labelled sessions the stage learns
# from (train/val roles), else use the shipped, pretrained one as it is.
models:
  segmenter: auto         # minkpanoptic's network (labelled train sessions; val selects)
  classical: auto         # the classical segmenter's rules (labelled val, else train, sessions)
  matcher: auto           # the learned matcher (labelled train/val pairs)
  nn: auto                # the nearest-neighbour threshold (labelled train/val pairs)
  finetune:               # training length of a stage that fine-tunes (from scratch: the presets')
    segment_epochs: 4     # the segmenter's epochs (the segment preset's other knobs apply)
    segment_lr: 0.0005    # the segmenter's lr0 (from scratch: the preset's train.lr, 0.005)
    segment_scratch: false # true: also train the segmenter from nothing beside it; val keeps the better
    matcher_steps: 60     # the matcher's steps (the matcher section's other knobs apply)

# `snakemake --cores 2 pretrain` (docs/models.md): the shipped models under models/, trained
# on members of the family of generated seasons (docs/synth.md), each with a model card.
pretrain:
  preset: demo            # synth preset the members are drawn at
  overrides: {row_length: 1.0}  # on every member: a 1 m row, minutes per season
  train_members: [100001, 100002, 100003, 100004, 100005, 100006, 100007, 100008]  # family seeds, role train
  tune_members: [200001, 200002]  # family seeds, role tune: checkpoint, bandwidth and rule selection
  segment_epochs: 48      # the segmenter's epochs (the segment preset's other knobs apply)
  matcher_steps: 600      # the matcher's steps (twice 300 for twice the pairs; the matcher section's other knobs apply)
  tied_pairs: false       # true: the matcher also learns on the new segmenter's fruit, tied to ground truth ...
  tie_iou: 0.25           # ... above this IoU
  out_dir: models         # relative to the repository

# Cluster runs (docs/cluster.md): GPUs the training rules ask for.
cluster:
  training_gpus: 0        # e.g. 1 on a SLURM cluster with GPU nodes (resource `gpu`)
