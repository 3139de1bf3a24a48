$schema: "https://json-schema.org/draft/2020-12/schema"
title: fruitpipe configuration (config/config.yaml)
description: >
  Every key of the configuration, with its type, range, default and meaning. This file is the
  one source of the defaults: Snakemake fills them in when it validates the config (so a typo
  in any key stops the workflow before any job, naming the key), and each step fills them in
  the same way when it validates the `--settings` it is given (fruitpipe.settings), so a step
  run by hand uses the defaults the workflow uses. config/config.yaml spells the same values
  out (a test checks that they agree).
type: object
additionalProperties: false
required: [sessions, seed]
properties:
  sessions:
    description: Path of the sessions sheet (TSV); relative paths are relative to the working directory.
    type: string
    minLength: 1
  seed:
    description: Seed of every random step (synthetic data, training, sampling).
    type: integer
    minimum: 0
    default: 0

  synth:
    description: >
      The synthetic season written by `fruitpipe synth`; the `synth` rule exists only when
      the sheet names scans under `out_dir`.
    type: object
    additionalProperties: false
    default: {}
    properties:
      preset:
        description: Named parameter set of the generator.
        enum: [demo, tiny]
        default: demo
      out_dir:
        description: Folder the synthetic scans and labels are written to.
        type: string
        minLength: 1
        default: results/demo
      family_member:
        description: >
          A member of the family of seasons (fruitpipe.synth.family): its seed, or `demo`; the
          parameters are that member's at the preset's size and its seed is its name. null: the
          preset's own season (seed: the top-level `seed`).
        type: [string, integer, "null"]
        default: null
      family_role:
        description: >
          The role the member is drawn for (a member of another role is refused); needs family_member.
        enum: [train, tune, test, null]
        default: null
      overrides:
        description: >
          Preset parameters to change (any field of fruitpipe.synth.params.SynthParams, e.g.
          row_length, angular_step_deg, misalign_translation_m); the generator checks the values.
        type: object
        default: {}
        propertyNames:
          enum: [n_sessions, start_date, days_between_sessions, roles, formats, row_length, plant_spacing,
                 gutter_width, gutter_depth, gutter_height, floor_half_width, gutter_colour, bag_colour,
                 floor_colour, post_colour, leaves_per_plant,
                 leaflet_length, leaflet_width_ratio, petiole_length, leaf_elevation_deg, leaf_droop,
                 leaflet_cup, leaflet_roll_deg,
                 leaf_colour, old_leaf_fraction, runners_per_plant, flowers_per_truss, fruit_per_metre,
                 trusses_per_plant, fruit_radius, fruit_elongation, fruit_irregularity, ripe_colour,
                 overripe_colour, pedicel_length, cluster_pull, growth_per_week, growth_speed,
                 ripening_per_week, ripening_speed, harvest_rates, new_fruit_rate, truss_sway,
                 big_move_probability, big_move, fruit_swing_deg, fruit_spin_deg, leaf_jitter_deg,
                 leaf_turnover, sun_elevation_deg, light_gain, light_tint, ambient, colour_noise, shadows,
                 angular_step_deg, scanner_offset, scanner_height, scanner_spacing, scanner_jitter,
                 oversampling, range_noise, range_noise_per_m, grazing_cutoff_deg, mixed_pixel_fraction,
                 position_error_m, position_error_deg, e57_local_frames, misalign_translation_m,
                 misalign_rotation_deg]

  registration:
    description: Session registration (align each session onto the reference).
    type: object
    additionalProperties: false
    default: {}
    properties:
      reference:
        description: "`first`: the first session by date (no chain); `previous`: the preceding session."
        enum: [first, previous]
        default: first
      transform:
        description: Used when the sheet has no `transform` value - none, icp, or a 4x4 matrix file.
        type: string
        minLength: 1
        default: none
      voxel_size:
        description: >
          Finest ICP scale (m), or `auto`: an eighth of the coarse voxel, at least the point spacing.
        oneOf: [{type: number, exclusiveMinimum: 0}, {const: auto}]
        default: auto
      coarse_voxel_size:
        description: >
          FPFH + RANSAC scale and first ICP scale (m), at least voxel_size; or `auto`: an eighth of
          the scene's thinnest extent, at least 8 point spacings.
        oneOf: [{type: number, exclusiveMinimum: 0}, {const: auto}]
        default: auto
      fruit_clearance:
        description: >
          Static structure = points at least this far from annotated fruit (m), or `auto`: the
          coarse voxel.
        oneOf: [{type: number, minimum: 0}, {const: auto}]
        default: auto
      coarse:
        description: "`auto`: RANSAC when ICP alone moves more than coarse_voxel_size."
        enum: [auto, always, never]
        default: auto
      method:
        description: ICP of the finest scale (`colored` = coloured ICP).
        enum: [point_to_plane, colored]
        default: point_to_plane
      max_correspondence:
        description: "Distance for the reported fitness and inlier RMSE (m), or `auto`: 2 voxels."
        oneOf: [{type: number, exclusiveMinimum: 0}, {const: auto}]
        default: auto
      min_fitness:
        description: A session whose fitness is below this fails.
        type: number
        minimum: 0
        maximum: 1
        default: 0.8
      max_rmse:
        description: "A session whose inlier RMSE is above this fails (m), or `auto`: 1.2 voxels."
        oneOf: [{type: number, exclusiveMinimum: 0}, {const: auto}]
        default: auto
      ransac_iterations:
        description: RANSAC iterations of the coarse estimate.
        type: integer
        minimum: 1
        default: 200000
      ransac_confidence:
        description: RANSAC stopping confidence.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.9999
      icp_iterations:
        description: ICP iterations per scale.
        type: integer
        minimum: 1
        default: 60

  matcher:
    description: The learned matcher (support clouds, encoder, attention matcher, its training).
    type: object
    additionalProperties: false
    default: {}
    properties:
      support:
        description: How the support cloud of a fruit is cut and voxelized.
        type: object
        additionalProperties: false
        default: {}
        properties:
          radius:
            description: Scan points within this distance of a fruit centre form its support (m).
            type: number
            exclusiveMinimum: 0
            default: 0.05
          voxel_size:
            description: Voxel of the sparse encoder (m).
            type: number
            exclusiveMinimum: 0
            default: 0.002
          max_points:
            description: Denser supports are cut to a seeded random subset of this size.
            type: integer
            minimum: 1
            default: 1024
      network:
        description: Matcher architecture and the distance mask.
        type: object
        additionalProperties: false
        default: {}
        properties:
          descriptor_dim:
            description: The encoder's last channel count (descriptor length z).
            type: integer
            minimum: 1
            default: 64
          model_dim:
            description: Transformer width d (a multiple of heads).
            type: integer
            minimum: 1
            default: 512
          ff_dim:
            description: Feed-forward width.
            type: integer
            minimum: 1
            default: 512
          heads:
            description: Attention heads.
            type: integer
            minimum: 1
            default: 8
          dropout:
            description: Dropout rate of the transformer.
            type: number
            minimum: 0
            exclusiveMaximum: 1
            default: 0.1
          pe_frequencies:
            description: NeRF positional-encoding bands per axis (2^0 .. 2^(n-1)).
            type: integer
            minimum: 0
            default: 6
          pe_scale:
            description: Offsets are divided by this before encoding (m).
            type: number
            exclusiveMinimum: 0
            default: 0.05
          match_radius:
            description: h; candidates farther than this get probability 0 (m).
            type: number
            exclusiveMinimum: 0
            default: 0.05
          spatial_prior:
            description: "Fused score: learned logit - beta * (distance / h)^2, beta learned."
            type: boolean
            default: true
          fruit_summary:
            description: Rows also carry size, point count and chromaticity of both fruit.
            type: boolean
            default: true
          summary_prior:
            description: "Fused score: - sum_k w_k min((change_k - mu_k)^2, cap_k); needs fruit_summary."
            type: boolean
            default: true
          summary_centre:
            description: >
              mu of the summary prior - pair (the median change of the pair's own confident
              mutual nearest neighbours, no labels needed) or training (the labelled pair's).
            enum: [pair, training]
            default: pair
          assignment:
            description: >
              One-to-one choice from the match probabilities - optimal (the largest product of
              the chosen probabilities, each fruit free to be new) or greedy (the paper's: the most
              probable pair first).
            enum: [optimal, greedy]
            default: optimal
          summary_centre_min_pairs:
            description: Fewest confident pairs for a pair's own mu; with fewer the training mu is used.
            type: integer
            minimum: 1
            default: 8
      train:
        description: Optimisation on the train/val pairs (the seed is the top-level `seed`).
        type: object
        additionalProperties: false
        default: {}
        properties:
          steps:
            description: AdamW steps.
            type: integer
            minimum: 1
            default: 200
          lr:
            description: Learning rate.
            type: number
            exclusiveMinimum: 0
            default: 0.0003
          cosine_decay:
            description: The learning rate falls along a cosine to 0 by the last step.
            type: boolean
            default: true
          weight_decay:
            description: AdamW weight decay.
            type: number
            minimum: 0
            default: 0.01
          injective_weight:
            description: lambda_inj of L_row + L_col.
            type: number
            minimum: 0
            default: 0.08
          no_match_weight:
            description: Cross-entropy weight of "no match" targets (null = 1).
            type: [number, "null"]
            minimum: 0
            default: 0.5
          val_fraction:
            description: Spatial split along the row - the last share validates.
            type: number
            exclusiveMinimum: 0
            exclusiveMaximum: 1
            default: 0.2
          window_fruit:
            description: Current fruit per step (a window along the row).
            type: integer
            minimum: 1
            default: 64
          eval_every:
            description: Steps between validation mF1 checks (the best one is kept).
            type: integer
            minimum: 1
            default: 10
          self_pairs:
            description: Share of steps on a self-pair (a scan against itself, moved and grown).
            type: number
            minimum: 0
            maximum: 1
            default: 0.5
      augment:
        description: Per-support perturbations and fruit dropout during training.
        type: object
        additionalProperties: false
        default: {}
        properties:
          rotation_deg:
            description: Per-axis U(-a, a) rotation of each support about its centre (degrees).
            type: number
            minimum: 0
            default: 30.0
          xyz_jitter:
            description: Per-point noise (m).
            type: number
            minimum: 0
            default: 0.001
          colour_jitter:
            description: Per-support colour shift (and half of it per point), RGB in [0, 1].
            type: number
            minimum: 0
            default: 0.05
          light_gain:
            description: Per session, brightness x U(1 - g, 1 + g).
            type: number
            minimum: 0
            exclusiveMaximum: 1
            default: 0.25
          light_tint:
            description: "... times (1 + N(0, t)) per colour channel."
            type: number
            minimum: 0
            default: 0.08
          centre_noise:
            description: Noise on the centres the matcher sees (m).
            type: number
            minimum: 0
            default: 0.002
          dropout_previous:
            description: Per step, a rate in U(0, this) of previous fruit is dropped.
            type: number
            minimum: 0
            maximum: 1
            default: 0.15
          dropout_current:
            description: "... and of current fruit (their previous fruit stay unmatched)."
            type: number
            minimum: 0
            maximum: 1
            default: 0.75

  baselines:
    description: Re-identification baselines - nearest neighbour and Riccardi et al.
    type: object
    additionalProperties: false
    default: {}
    properties:
      nn:
        description: Optuna search for the nearest-neighbour epsilon on the training pair(s).
        type: object
        additionalProperties: false
        default: {}
        properties:
          trials:
            description: Trials of the study (a kept study is reused and topped up).
            type: integer
            minimum: 1
            default: 60
          low:
            description: Smallest epsilon searched, log scale (m).
            type: number
            exclusiveMinimum: 0
            default: 0.002
          high:
            description: Largest epsilon searched (m).
            type: number
            exclusiveMinimum: 0
            default: 0.2
      riccardi:
        description: Sector-histogram descriptor and Hungarian matching within a gate.
        type: object
        additionalProperties: false
        default: {}
        properties:
          radius:
            description: Neighbourhood counted in a fruit's descriptor (m).
            type: number
            exclusiveMinimum: 0
            default: 0.25
          n_azimuth:
            description: Azimuth slices.
            type: integer
            minimum: 1
            default: 8
          n_elevation:
            description: Elevation bands of equal solid angle.
            type: integer
            minimum: 1
            default: 4
          n_shells:
            description: Radial shells (1 = angular sectors only).
            type: integer
            minimum: 1
            default: 2
          gate:
            description: Largest centre distance a match may span (m).
            type: number
            exclusiveMinimum: 0
            default: 0.1
          tie_weight:
            description: Cost per gate of centre distance - equal descriptors go to the closest.
            type: number
            minimum: 0
            default: 0.001

  reid_eval:
    description: Re-identification evaluation - what is scored, and how.
    type: object
    additionalProperties: false
    default: {}
    properties:
      methods:
        description: >
          Matchers scored (attention = the learned matcher, priors = its fitted priors alone,
          network = its learned logit alone, an ablation).
        type: array
        items: {enum: [nn, riccardi, priors, network, attention]}
        minItems: 1
        uniqueItems: true
        default: [nn, riccardi, priors, attention]
      instances:
        description: >
          Current-side fruit - ground_truth and/or instance sources (minkpanoptic, classical,
          or any folder of results/instances/ and results/fruits/ written outside the workflow).
        type: array
        items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
        minItems: 1
        uniqueItems: true
        default: [ground_truth, minkpanoptic, classical]
      levels:
        description: IoU thresholds tying predicted fruit to ground truth.
        type: array
        items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
        minItems: 1
        default: [0.05, 0.10, 0.15, 0.20, 0.25, 0.30]
      iou_mode:
        description: "`points`: exact, from per-point labels; `sphere`: the reference code's balls."
        enum: [points, sphere]
        default: points
      min_points:
        description: >
          Labelled fruit seen by fewer points are left out of the ground-truth fruit tables
          (training, tuning and scores of re-identification), as segment.evaluate.min_points
          leaves them out of PQ; 0 keeps every labelled fruit.
        type: integer
        minimum: 0
        default: 20

  segment:
    description: Fruit instance segmentation - the sparse U-Net (minkpanoptic) and the classical baseline.
    type: object
    additionalProperties: false
    default: {}
    properties:
      preset:
        description: The name of the preset (in `presets`) the workflow trains and infers with.
        type: string
        default: cpu
      min_thickness:
        description: >-
          Segments of the learned segmenter whose smallest principal spread is under this share
          of their largest are leaf blades and become background (a sphere cap seen to 30° from
          its pole has 0.15, a hemisphere 0.5; segment/shape.py). 0 keeps every segment.
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.15
      max_piece_residual:
        description: >-
          After leaf blades are left out, touching segments of the learned segmenter are joined,
          the best-fitting pair first, while each one's points lie on the sphere fitted to both
          within this share of its radius (root mean square): pieces of one fruit that mean shift
          cut apart (segment/pieces.py). 0 joins none.
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.12
      min_confidence:
        description: >-
          Last, segments of the learned segmenter whose points' mean fruit probability is under
          this become background: the network is unsure of them, and off the family they are
          mostly bits of leaves, stems and calyces (segment/unsure.py). 0 keeps every segment.
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.8
      self_train:
        description: >-
          Then the learned segmenter is fine-tuned on each scan, labelled by its own segments once
          the rules above have run (fruit-or-not only, the offset loss off), and the scan is
          segmented again by the adapted copy and the segmenter together, their fruit
          probabilities and offsets averaged (segment/selftrain.py). It learns the scan's
          leaves, light and scanner, which no pretraining row showed it. Each scan on its own,
          so a new week changes no other. `auto`: when the segmenter is the shipped one as it is
          (models.segmenter resolved to pretrained: no label of the row taught it anything);
          true: always; false: segment once.
        oneOf: [{const: auto}, {type: boolean}]
        default: auto
      self_train_epochs:
        description: >-
          Epochs of the self-training, each the preset's length; 4 is a fine-tuning's length.
        type: integer
        minimum: 1
        default: 4
      self_train_lr:
        description: >-
          lr0 of the self-training; the preset's train block gives its other knobs.
        type: number
        exclusiveMinimum: 0
        default: 0.0005
      presets:
        description: >
          Named presets, name -> preset; a preset may give only what differs from the defaults
          (the `cpu` preset's values).
        type: object
        additionalProperties: {$ref: "#/$defs/segment_preset"}
        default: {cpu: {}}
      classical:
        description: The classical baseline - colour/geometry rules + DBSCAN, tuned on val by Optuna.
        type: object
        additionalProperties: false
        default: {}
        properties:
          voxel_size:
            description: Features and clustering run on voxels of this size (m).
            type: number
            exclusiveMinimum: 0
            default: 0.004
          neighbours:
            description: Voxels in a surface-variation neighbourhood.
            type: integer
            minimum: 3
            default: 24
          n_trials:
            description: Optuna trials.
            type: integer
            minimum: 1
            default: 60
      evaluate:
        description: Panoptic scoring.
        type: object
        additionalProperties: false
        default: {}
        properties:
          min_points:
            description: Unmatched segments smaller than this are neither FP nor FN.
            type: integer
            minimum: 0
            default: 20

  growth:
    description: Season-long tracks and growth tables, inspection clouds, track scores.
    type: object
    additionalProperties: false
    default: {}
    properties:
      method:
        description: Matcher whose links make the tracks.
        enum: [nn, riccardi, priors, network, attention]
        default: attention
      instances:
        description: Fruit source - ground_truth or an instance source's name (see reid_eval.instances).
        type: string
        pattern: "^[A-Za-z0-9_-]+$"
        default: minkpanoptic
      max_gap:
        description: Sessions a fruit may be missed and keep its track.
        type: integer
        minimum: 0
        default: 1
      gap_distance:
        description: Metres a re-found fruit may lie from its track's last centre.
        type: number
        minimum: 0
        default: 0.03
      tracking_tau:
        description: Point IoU tying a predicted fruit to a ground-truth fruit when scoring tracks.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.5

  report:
    description: The figures of `snakemake --report results/report.html`.
    type: object
    additionalProperties: false
    default: {}
    properties:
      protocol:
        description: Re-identification protocol of the radar.
        enum: [reference, strict]
        default: reference
      protocols:
        description: One panel each in the mF1-by-level plot.
        type: array
        items: {enum: [reference, strict]}
        minItems: 1
        default: [reference, strict]
      growth_tracks:
        description: Tracks drawn in the growth curves (a seeded sample, longest first).
        type: integer
        minimum: 1
        default: 12
      match_methods:
        description: Methods with match pictures (null = every scored method, reid_eval.methods).
        type: [array, "null"]
        items: {enum: [nn, riccardi, priors, network, attention]}
        default: null
      match_instances:
        description: Instance sources with match pictures (null = reid_eval.instances).
        type: [array, "null"]
        items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
        default: null
      section_start:
        description: x where the match pictures' row section starts (m); null = the row's start.
        type: [number, "null"]
        default: null
      section_length:
        description: Length of that section (m); 0 = the whole row.
        type: number
        minimum: 0
        default: 1.0
      match_level:
        description: IoU tying predicted fruit to ground truth in the match pictures.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.10
      max_points:
        description: Scan points drawn at most under a match picture.
        type: integer
        minimum: 1
        default: 150000

  models:
    description: >
      Which model each stage segments or matches with (docs/models.md): `pretrained` (the shipped
      file under models/, trained on generated seasons by `snakemake pretrain`), `finetune` (start
      from the shipped model, fit on the sheet's labelled sessions), `train` (from scratch on
      them) or the path of a model file; `auto`: finetune when the sheet has the labelled
      sessions the stage learns from, pretrained when it has none.
    type: object
    additionalProperties: false
    default: {}
    properties:
      segmenter:
        description: The sparse U-Net (minkpanoptic); learns from labelled train sessions (val selects).
        type: string
        minLength: 1
        default: auto
      classical:
        description: The classical segmenter's tuned rules; learns from labelled val (else train) sessions.
        type: string
        minLength: 1
        default: auto
      matcher:
        description: The learned matcher (encoder, attention, priors); learns from labelled train/val pairs.
        type: string
        minLength: 1
        default: auto
      nn:
        description: The nearest-neighbour threshold; learns from labelled train/val pairs.
        type: string
        minLength: 1
        default: auto
      finetune:
        description: >
          The training length of a stage that fine-tunes (its other training knobs apply): a
          shipped model needs a fraction of the from-scratch budget, and a row's adaptation
          should take minutes.
        type: object
        additionalProperties: false
        default: {}
        properties:
          segment_epochs:
            description: Epochs of the segmenter's fine-tuning (the from-scratch length is the preset's).
            type: integer
            minimum: 1
            default: 4
          segment_lr:
            description: >
              The segmenter's lr0 when fine-tuning (from scratch: the preset's train.lr). The
              shipped weights are settled; at the preset's lr0 four epochs on one early week moved
              them off what held in the row's later weeks.
            type: number
            exclusiveMinimum: 0
            default: 0.0005
          segment_scratch:
            description: >
              Beside fine-tuning, also train the segmenter preset from nothing on the same
              sessions (its own epochs and lr0) and keep whichever scores the higher val fruit PQ.
              Off by default: the val week of a season is the train week's plants a week on, so
              a network trained from nothing on one week scores high there and still fails the
              later weeks, once fruit ripen (docs/models.md). For labelled sessions of
              independent rows. Costs the from-scratch training time.
            type: boolean
            default: false
          matcher_steps:
            description: Steps of the matcher's fine-tuning (the from-scratch length is matcher.train.steps).
            type: integer
            minimum: 1
            default: 60

  pretrain:
    description: >
      `snakemake pretrain`: the shipped models, trained on members of the family of generated
      seasons (docs/models.md) and installed under models/ with a model card each.
    type: object
    additionalProperties: false
    default: {}
    properties:
      preset:
        description: Synth preset the members are drawn at (their size).
        enum: [demo, tiny]
        default: demo
      overrides:
        description: Generator parameters set on every member (as synth.overrides), e.g. a shorter row.
        type: object
        default: {row_length: 1.0}
      train_members:
        description: Family seeds of role train the models learn from.
        type: array
        items: {type: integer, minimum: 100000, maximum: 199999}
        minItems: 1
        default: [100001, 100002, 100003, 100004, 100005, 100006, 100007, 100008]
      tune_members:
        description: Family seeds of role tune that select checkpoints, bandwidth and thresholds.
        type: array
        items: {type: integer, minimum: 200000, maximum: 299999}
        minItems: 1
        default: [200001, 200002]
      segment_epochs:
        description: Epochs of the segmenter's training (the preset's other training knobs apply).
        type: integer
        minimum: 1
        default: 48
      matcher_steps:
        description: Steps of the matcher's training (the matcher section's other knobs apply).
        type: integer
        minimum: 1
        default: 600
      tied_pairs:
        description: "The matcher also learns every train pair as the new segmenter sees it: its fruit tied to ground truth by point IoU above tie_iou (fruitpipe reid tie)."
        type: boolean
        default: false
      tie_iou:
        description: "IoU above which the new segmenter's fruit of a train member stands for a ground-truth fruit (the matcher's predicted-fruit pairs)."
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.25
      out_dir:
        description: Folder the models and their cards are installed in (relative to the repository).
        type: string
        minLength: 1
        default: models

  cluster:
    description: Cluster runs - resources the training rules ask for.
    type: object
    additionalProperties: false
    default: {}
    properties:
      training_gpus:
        description: The `gpu` resource of the training rules (e.g. 1 on a SLURM cluster with GPU nodes).
        type: integer
        minimum: 0
        default: 0

$defs:
  segment_preset:
    description: One segmentation preset - network, training and full-row inference.
    type: object
    additionalProperties: false
    default: {}
    properties:
      model:
        description: Sparse U-Net architecture.
        type: object
        additionalProperties: false
        default: {}
        properties:
          voxel_size:
            description: Voxel of the network (m).
            type: number
            exclusiveMinimum: 0
            default: 0.005
          channels:
            description: Widths of the stem, 4 encoder and 4 decoder stages.
            type: array
            items: {type: integer, minimum: 1}
            minItems: 9
            maxItems: 9
            default: [16, 16, 32, 48, 64, 64, 48, 32, 32]
          offset_channels:
            description: Widths of the offset head's k3 conv layers.
            type: array
            items: {type: integer, minimum: 1}
            minItems: 1
            default: [32, 32, 16]
          offset_hidden:
            description: Width of the offset head's hidden layer.
            type: integer
            minimum: 1
            default: 16
          position:
            description: "Where in space the network is told a point is: tile (its tile-centred xyz, as the reference; the network can learn how high fruit hang in a tile, which moves with the scan's extent) or voxel (only its place inside its voxel, in voxel units: the same wherever the row stands)."
            enum: [tile, voxel]
            default: voxel
      train:
        description: "AdamW, lr = lr0 * lr_decay^epoch, gradient clipping, checkpoint by val fruit PQ."
        type: object
        additionalProperties: false
        default: {}
        properties:
          epochs:
            type: integer
            minimum: 1
            description: Training epochs.
            default: 16
          steps_per_epoch:
            type: integer
            minimum: 1
            description: Optimiser steps per epoch.
            default: 12
          batch_size:
            type: integer
            minimum: 1
            description: Crops per step.
            default: 2
          lr:
            type: number
            exclusiveMinimum: 0
            description: AdamW lr0.
            default: 0.005
          lr_decay:
            type: number
            exclusiveMinimum: 0
            maximum: 1
            description: lr = lr0 * lr_decay^epoch.
            default: 0.97
          weight_decay:
            type: number
            minimum: 0
            description: AdamW weight decay.
            default: 0.0001
          grad_clip:
            type: number
            exclusiveMinimum: 0
            description: Gradient-norm clipping.
            default: 1.0
          crop_width:
            type: number
            exclusiveMinimum: 0
            description: Training crops' width along the row (m).
            default: 0.3
          val_every:
            type: integer
            minimum: 1
            description: Epochs between checkpoint selections on val (the last epoch is always validated).
            default: 4
          ema_decay:
            type: number
            minimum: 0
            exclusiveMaximum: 1
            description: >-
              Per-step decay of the moving average of the weights that are scored on val and kept
              (0 scores the raw weights; 0.98 averages over about 50 steps, four epochs of the cpu preset).
            default: 0.98
          loss:
            description: Weights of the three loss terms.
            type: object
            additionalProperties: false
            default: {}
            properties:
              ce: {type: number, minimum: 0, default: 2.0, description: Cross-entropy weight.}
              lovasz: {type: number, minimum: 0, default: 10.0, description: "Lovasz-softmax weight."}
              offset: {type: number, minimum: 0, default: 10.0, description: Offset-regression weight.}
          augment:
            description: Crop augmentation.
            type: object
            additionalProperties: false
            default: {}
            properties:
              yaw: {type: boolean, default: true, description: Random rotation about z.}
              flip: {type: boolean, default: true, description: Random x/y flips.}
              scale:
                description: x/y scale range.
                type: array
                items: {type: number, exclusiveMinimum: 0}
                minItems: 2
                maxItems: 2
                default: [0.97, 1.03]
              jitter_sigma: {type: number, minimum: 0, default: 0.0005, description: Per-point noise (m).}
              jitter_clip: {type: number, minimum: 0, default: 0.002, description: Noise clip (m).}
              keep:
                description: "Share of a crop's points kept, uniform in [low, high] per crop (another scan density); [1, 1] keeps all."
                type: array
                items: {type: number, exclusiveMinimum: 0, maximum: 1}
                minItems: 2
                maxItems: 2
                default: [1.0, 1.0]
              light_gain: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Per crop, colours x U(1 - this, 1 + this) (another light)."}
              light_tint: {type: number, minimum: 0, default: 0.0, description: "Per crop, colours x (1 + N(0, this)) per channel (another white balance)."}
      infer:
        description: Full-row inference - tiles, stitching and mean shift.
        type: object
        additionalProperties: false
        default: {}
        properties:
          tile_width:
            type: number
            exclusiveMinimum: 0
            description: Tile width along the row (m).
            default: 0.3
          tile_overlap:
            type: number
            minimum: 0
            description: Tile overlap (m); keeps fruit up to overlap/2 - seam_margin radius whole.
            default: 0.1
          seam_margin:
            type: number
            minimum: 0
            description: An instance this close to a tile's cut edge is left to the neighbour (m).
            default: 0.004
          bandwidth:
            type: number
            exclusiveMinimum: 0
            description: Mean-shift bandwidth before the grid search on val (in bandwidth_unit).
            default: 1.5
          bandwidth_grid:
            description: Bandwidths tried on val; the best is stored in the checkpoint (in bandwidth_unit).
            type: array
            items: {type: number, exclusiveMinimum: 0}
            minItems: 1
            default: [1, 1.25, 1.5, 1.75, 2, 2.5]
          bandwidth_unit:
            description: >-
              m, or multiples of a scale measured on each row: centre_spread, the scatter of
              neighbouring fruit points' predicted centres; centre_extent, the scatter of one
              fruit's predicted centres about their mode (segment/infer.py).
            enum: [m, centre_spread, centre_extent]
            default: centre_extent
          min_cluster_points:
            type: integer
            minimum: 1
            description: Smallest mean-shift cluster kept.
            default: 10
          turns:
            type: integer
            minimum: 1
            maximum: 8
            description: >-
              Views of each tile, turned by 360/turns degrees about the vertical axis, whose
              fruit probabilities and centre offsets are averaged (1 - the network once, as the
              reference). Training's validation and bandwidth grid use it, and the checkpoint
              stores it with the bandwidth chosen under it: inference runs a checkpoint with its
              own turns.
            default: 2
          shifts:
            type: integer
            minimum: 1
            maximum: 8
            description: >-
              Voxel grids per view, the j-th offset by j/shifts of a voxel along each axis,
              whose outputs are averaged with the turns' (1 - one grid, as the reference). A
              point near a voxel's face is seen from both sides of it, which steadies the fruit
              boundary and the predicted centres. Like the tiles, it is read from the settings
              at inference, not from the checkpoint: the bandwidth, in the row's centre extents
              measured under the same views, carries over (docs/segmentation.md).
            default: 2
