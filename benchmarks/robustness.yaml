# The default controller across a family of cells, tasks and sensors:
#   grinding-sweep benchmarks/robustness.yaml --out runs/robustness --report benchmarks/robustness.md
# Every point is the Paper scenario (its whole path) with the changes listed;
# the start pose is solved for each (robot.initial_q_deg omitted).
title: "Robustness: the default controller across walls, forces, tools and sensors"
description: >-
  Each point is one grinding-sim run of the Paper scenario (the whole 27 s path,
  the sensors' noise and vibration and the grinding process on, the safety
  supervisor acting) with the overrides in its row, the start pose solved. A point
  that physics rules out is refused when the scenario loads (exit 2, the reason
  in the verdict: reach, joint limits, torque, or a wrist too soft for the force
  on a soft wall, which names the stiffness that holds it); every other point is
  held to the closed-loop bounds below. The default controller leaves our
  wrist-moment compensation off (gains.wrist_moment_compensation): it rings, a
  3.5-4 Hz limit cycle through the moving average's 0.1 s lag on the wall pitched
  +8 deg (the last points run it on, whole and half;
  benchmarks/robustness_compensation.md runs every point it made miss). Under 3x
  the F/T noise the supervisor's force bands widen to the raw force's noise band
  (4 sigma), so the noise alone never trips them.
scenario_name: Paper
set: ["camera.enabled=false"]
bounds:
  completed: {equals: true}
  impact_overshoot_N: {max: 2.0}
  touchdown_peak_over_target: {max: 1.05}
  contact_force_max_over_target: {max: 1.05}
  force_error_rms_N: {max: 2.0}
  force_error_max_N: {max: 5.0}
  path_error_max_mm: {max: 5.0}
points:
  - []                                   # the default
  # Walls tilted in yaw, in pitch, and both (the controller is told).
  - ["wall.yaw_deg=-8"]
  - ["wall.yaw_deg=-4"]
  - ["wall.yaw_deg=4"]
  - ["wall.yaw_deg=8"]
  - ["wall.pitch_deg=-8"]
  - ["wall.pitch_deg=-4"]
  - ["wall.pitch_deg=4"]
  - ["wall.pitch_deg=8"]
  - ["wall.yaw_deg=8", "wall.pitch_deg=8"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8"]
  - ["wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=-8"]
  # Walls 8 cm nearer to 6 cm farther, 10 cm lower or higher.
  - ["wall.distance_m=0.82"]
  - ["wall.distance_m=0.86"]
  - ["wall.distance_m=0.93"]
  - ["wall.distance_m=0.96"]
  - ["wall.height_m=0.45"]
  - ["wall.height_m=0.50"]
  - ["wall.height_m=0.60"]
  - ["wall.height_m=0.65"]
  # Forces 30-120 N (the force bounds scale with F_final: at most 1.05 F_final).
  - ["task.force_N=30"]
  - ["task.force_N=50"]
  - ["task.force_N=100"]
  - ["task.force_N=120"]
  # Side-force coefficients 0.2-0.4.
  - ["tool.tangential_force_coefficient=0.3"]
  - ["tool.tangential_force_coefficient=0.4"]
  # Path speeds up to 2x the paper's.
  - ["task.v_max_m_per_s=0.0225"]
  - ["task.v_max_m_per_s=0.03"]
  # F/T noise up to 3x.
  - ["ft_sensor.force_noise_std_N=4.0", "ft_sensor.torque_noise_std_Nm=0.1"]
  - ["ft_sensor.force_noise_std_N=6.0", "ft_sensor.torque_noise_std_Nm=0.15"]
  # Walls 10x softer to 10x stiffer.
  - ["wall.hydroelastic_modulus_Pa=1e5"]
  - ["wall.hydroelastic_modulus_Pa=3e5"]
  - ["wall.hydroelastic_modulus_Pa=3e6"]
  - ["wall.hydroelastic_modulus_Pa=1e7"]
  # Combinations.
  - ["task.force_N=120", "wall.hydroelastic_modulus_Pa=1e5"]
  - ["task.force_N=30", "wall.hydroelastic_modulus_Pa=1e7"]
  - ["task.v_max_m_per_s=0.03", "wall.yaw_deg=8", "wall.pitch_deg=-8"]
  - ["ft_sensor.force_noise_std_N=6.0", "task.force_N=30"]
  - ["tool.tangential_force_coefficient=0.4", "task.force_N=120"]
  - ["wall.yaw_deg=-8", "wall.pitch_deg=8", "wall.hydroelastic_modulus_Pa=1e7"]
  - ["wall.distance_m=0.82", "wall.height_m=0.45"]
  - ["wall.distance_m=0.96", "wall.height_m=0.65"]
  # The fix the soft wall's refusals name: a wrist stiff enough for the force.
  - ["wall.hydroelastic_modulus_Pa=1e5", "gains.k_i_Nm_per_rad=15"]
  - ["task.force_N=120", "wall.hydroelastic_modulus_Pa=1e5", "gains.k_i_Nm_per_rad=24"]
  # 3x the F/T noise with twice the paper's moving average (the impact's overshoot).
  - ["ft_sensor.force_noise_std_N=6.0", "ft_sensor.torque_noise_std_Nm=0.15",
     "gains.filter_samples=400"]
  # The wall pitched +8 deg with the wrist-moment compensation on, whole and
  # half (gains.wrist_moment_compensation_fraction): why the default leaves it off.
  - ["wall.pitch_deg=8", "gains.wrist_moment_compensation=true"]
  - ["wall.pitch_deg=8", "gains.wrist_moment_compensation=true",
     "gains.wrist_moment_compensation_fraction=0.5"]
