# The wrist-moment compensation on (gains.wrist_moment_compensation=true, the
# default before it went off), on the points of robustness.yaml where it made
# the controller miss a bound, and on the default's cell:
#   grinding-sweep benchmarks/robustness_compensation.yaml --out runs/robustness-compensation --workers 2 --report benchmarks/robustness_compensation.md
# Why the default leaves it off.
title: "Robustness with the wrist-moment compensation on"
description: >-
  Each point is one of benchmarks/robustness.yaml's, run again with
  gains.wrist_moment_compensation true and every other setting the same (the
  Paper scenario, its whole path, the start pose solved): the default's cell and
  the points that missed a bound when the compensation was on by default. A point
  that meets the bounds in robustness.md (compensation off) and misses them here
  misses them because of the compensation; it buys a smaller centre-of-pressure
  offset on the paper's cell (benchmarks/ablation.md), at the price of the
  3.5-4 Hz limit cycle its lag makes on the tilted and lower walls.
scenario_name: Paper
set: ["camera.enabled=false", "gains.wrist_moment_compensation=true"]
bounds:
  completed: {equals: true}
  impact_overshoot_N: {max: 2.0}
  touchdown_peak_over_target: {max: 1.05}
  contact_force_max_over_target: {max: 1.05}
  force_error_rms_N: {max: 2.0}
  force_error_max_N: {max: 5.0}
  path_error_max_mm: {max: 5.0}
points:
  - []
  - ["wall.pitch_deg=8"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8"]
  - ["wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["wall.height_m=0.45"]
  - ["tool.tangential_force_coefficient=0.4"]
  - ["ft_sensor.force_noise_std_N=6.0", "ft_sensor.torque_noise_std_Nm=0.15"]
  - ["task.force_N=120", "wall.hydroelastic_modulus_Pa=1e5", "gains.k_i_Nm_per_rad=24"]
  - ["task.v_max_m_per_s=0.03", "wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["ft_sensor.force_noise_std_N=6.0", "task.force_N=30"]
  - ["tool.tangential_force_coefficient=0.4", "task.force_N=120"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8", "wall.hydroelastic_modulus_Pa=1e7"]
  - ["wall.distance_m=0.82", "wall.height_m=0.45"]
