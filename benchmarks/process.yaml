# The process study: what the normal force, the path speed and the step-over
# between passes do to the wall, on a raster over a 0.2 m x 0.1 m patch.
#   grinding-sweep benchmarks/process.yaml --out runs/process --workers 2
#   python benchmarks/process_report.py runs/process    # benchmarks/process.md and its plots
# 27 runs, 2400 s of simulated time in all (the 5 mm/s rasters take up to
# 230 s each): about an hour on two free cores.
title: "Process study: force, path speed and step-over on a raster"
description: >-
  Each point is one grinding-sim run of the Paper scenario (the default controller,
  the sensors' noise and vibration and the grinding process on, the safety supervisor
  acting) on a raster over the 0.2 m x 0.1 m patch whose corner is (-0.1, -0.05) m
  on the wall: passes along x, step-overs of 0.25, 0.5 and 1.0 disc diameters
  (31.25, 62.5, 125 mm; as many passes as cover the 0.1 m: 5, 3, 2, so each
  raster's passes span 125 mm across), at normal forces of 40, 80, 120 N and path
  speeds of 5, 15, 30 mm/s. The removal map is the simulated cell's (the contact's
  pressure field, grinding.cell.removal; e_c = 10 J/mm^3); its metrics are over the
  intended region (the raster's patch: grinding.evaluation.removal_map).
scenario_name: Paper
set: ["camera.enabled=false", "task.waypoints_m=null", "task.raster.origin_m=[-0.1, -0.05]",
      "task.raster.size_m=[0.2, 0.1]", "task.raster.direction=x"]
grid:
  task.force_N: [40, 80, 120]
  task.v_max_m_per_s: [0.005, 0.015, 0.03]
  task.raster.step_over_m: [0.03125, 0.0625, 0.125]
figures: true
# What the default controller must hold at every point, and an even surface:
# the removal's bounds are those the paper's force and speeds (80 N, 5-30 mm/s)
# meet at step-overs up to half the disc's diameter, and a whole diameter misses
# (benchmarks/process.md); tests/evaluation/test_removal_run.py holds a short raster to them.
bounds:
  completed: {equals: true}
  force_error_rms_N: {max: 2.0}
  path_error_max_mm: {max: 5.0}
  removal_coverage_fraction: {min: 0.99}
  removal_uniformity: {max: 0.3}
