$schema: "https://json-schema.org/draft/2020-12/schema"
title: one row of the sessions sheet (config/sessions.tsv)
description: >
  One scan session per row; every value is read as text. Checks that need the whole sheet
  or the file system (unique ids, real calendar dates, existing files) are made by
  rules/common.smk.
type: object
properties:
  session:
    description: Unique id, used in every file name.
    type: string
    pattern: "^[A-Za-z0-9_-]+$"
  date:
    description: ISO date (YYYY-MM-DD); the sessions are ordered by it.
    type: string
    pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}$"
  scan:
    description: Path of the scan (.e57, .ply, .las or .laz), relative to the working directory.
    type: string
    pattern: "\\.([eE]57|[pP][lL][yY]|[lL][aA][sSzZ])$"
  labels:
    description: >
      Empty (no ground truth), `embedded` (a per-point `instance` field in the PLY/LAS
      file) or the path of a sidecar .parquet with one column `instance`.
    type: string
    default: ""
    pattern: "^(|embedded|.+\\.parquet)$"
  role:
    description: train, val, test, or empty (inference only).
    type: string
    default: ""
    enum: ["", train, val, test]
  transform:
    description: Empty, the path of a 4x4 matrix file, or `icp` (see registration).
    type: string
    default: ""
  units:
    description: >
      Unit of the scan's coordinates, converted to metres at ingest: m (default, also when
      empty or when the column is left out), cm or mm. E57 stores metres by its standard,
      so an E57 row takes only m.
    type: string
    default: m
    enum: ["", m, cm, mm]
required: [session, date, scan]
