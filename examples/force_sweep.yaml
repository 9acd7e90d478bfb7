# A small study: the Short stroke at three forces on two wall pitches (6 runs).
#   .venv/bin/grinding-sweep examples/force_sweep.yaml --out runs/force-sweep --workers 2
title: "The Short stroke at 40-120 N on a flat and a pitched wall"
description: >-
  Each point is one grinding-sim run of the Short scenario with the overrides in
  its row; the report holds each to the closed-loop bounds below.
scenario_name: Short
set: ["camera.enabled=false"]
grid:
  task.force_N: [40, 80, 120]
  wall.pitch_deg: [0, 3]
bounds:
  completed: {equals: true}
  force_error_rms_N: {max: 2.0}
  path_error_max_mm: {max: 5.0}
columns: [removal_rate_mm3_per_s]
