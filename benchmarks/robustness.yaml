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
# Why each point that misses misses, and what fixes it (found by the runs
# named; grinding-sweep writes it into the point's verdict).
causes:
  "ft_sensor.force_noise_std_N=6.0; ft_sensor.torque_noise_std_Nm=0.15": >-
    the F/T noise through the force loop: the true force's largest excess over
    F_d at touch-down grows with the noise (0.58 N at the paper's noise, 1.47 N
    at 2x, 2.00 N at 3x). Fix: a moving average twice the paper's
    (gains.filter_samples=400, point-045: 1.64 N, every bound met).
  "ft_sensor.force_noise_std_N=6.0; task.force_N=30": >-
    the same noise at 30 N, where 6 N of noise is a fifth of the force. Not
    fixed: the 400-sample average (run by hand) lowers the overshoot to 1.45 N
    but its lag lifts the touch-down to 1.07 F_final (and the maximum to 1.08).
  "task.v_max_m_per_s=0.03; wall.yaw_deg=8; wall.pitch_deg=-8": >-
    at twice the paper's path speed on the wall tilted both ways the true
    force ripples on the first stroke (std 1.9 N) and touches 84.1 N, 1.052
    F_final; the same wall at the paper's speed (point-011) and the flat wall at
    twice it (point-028) meet every bound. Not fixed; the fixed wrist
    setpoints (gains.wrist_setpoint=initial, run by hand) make it worse (a
    force_error trip).
  "tool.tangential_force_coefficient=0.4; task.force_N=120": >-
    the 48 N side force against the position loop (Table 1's K_Pr = 1000):
    the disc lags 4.5 mm behind the path along the strokes and the normal force
    ripples by +-10 N. Fix: a stiffer position loop (gains.K_Pr=2000,
    gains.K_Dr=90, the same damping ratio: path error 3.1 mm, 1.04 F_final,
    every bound met; run by hand, grinding-sim with those --set).
  "wall.yaw_deg=-8; wall.pitch_deg=8; wall.hydroelastic_modulus_Pa=1e7": >-
    on the stiff wall tilted both ways the disc whirls on its face: the centre
    of pressure circles at 24-36 mm at about 10 Hz and the true force swings
    64-92 N, growing along the last strokes (std 2 N, then 6.6 N). Not fixed:
    twice the wrist damping (gains.d_i=2) gives 1.055 F_final and a 3.4 N
    impact overshoot, a wrist 3x stiffer (gains.k_i_Nm_per_rad=30) 1.07 and
    1.1 N, the fixed wrist setpoints trip force_error (runs by hand).
  "wall.pitch_deg=8; gains.wrist_moment_compensation=true": >-
    the wrist-moment compensation, on: it acts on the moving average's lateral
    force 0.1 s late and rings at 3.5-4 Hz (the true force +-5 N on the first
    stroke while the filtered force holds). Fix: the default, with it off
    (point-008); half of it (point-047) meets the bounds here
    (benchmarks/robustness_compensation.md runs it whole on every point it
    made miss).
