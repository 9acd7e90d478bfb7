# The points of robustness.yaml that miss a bound, again with the wrist-moment
# compensation off (gains.wrist_moment_compensation=false: Eq. 14 alone), the
# rest of the default controller unchanged:
#   grinding-sweep benchmarks/robustness_compensation.yaml --out runs/robustness-compensation --workers 2 --report benchmarks/robustness_compensation.md
# Which misses the compensation causes, and which it does not.
title: "Robustness's misses, with the wrist-moment compensation off"
description: >-
  Each point is one of benchmarks/robustness.yaml's that misses a bound with the
  default controller (robustness.md), run again with gains.wrist_moment_compensation
  false and every other setting the same (the Paper scenario, its whole path, the
  start pose solved). A point that meets the bounds here misses them there because
  of the compensation; one that misses here too has another cause.
scenario_name: Paper
set: ["camera.enabled=false", "gains.wrist_moment_compensation=false"]
bounds:
  completed: {equals: true}
  impact_overshoot_N: {max: 2.0}
  touchdown_peak_over_target: {max: 1.05}
  contact_force_max_over_target: {max: 1.05}
  force_error_rms_N: {max: 2.0}
  force_error_max_N: {max: 5.0}
  path_error_max_mm: {max: 5.0}
points:
  - ["wall.pitch_deg=8"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8"]
  - ["wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["wall.height_m=0.45"]
  - ["tool.tangential_force_coefficient=0.4"]
  - ["ft_sensor.force_noise_std_N=6.0", "ft_sensor.torque_noise_std_Nm=0.15"]
  - ["task.force_N=120", "wall.hydroelastic_modulus_Pa=1e5"]
  - ["task.v_max_m_per_s=0.03", "wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["ft_sensor.force_noise_std_N=6.0", "task.force_N=30"]
  - ["tool.tangential_force_coefficient=0.4", "task.force_N=120"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8", "wall.hydroelastic_modulus_Pa=1e7"]
  - ["wall.distance_m=0.82", "wall.height_m=0.45"]
