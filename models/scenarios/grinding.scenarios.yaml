# Grinding scenarios. Each top-level key is one scenario (see grinding/scenario.py
# for every field, its unit and the paper's symbol). Fields a scenario omits
# keep the dataclass defaults, which are the paper's experiment; the values the
# paper reports are restated in Paper for readability.
#
# Load one with `grinding-sim --scenario FILE --scenario-name NAME`, and
# override any field with `--set dotted.path=value`.

Paper: &Paper
  task: &PaperTask
    force_N: 80.0              # F^d_final, Eq. 13
    ramp_time_s: 1.0           # w, Eq. 13
    initial_force_N: 0.0       # F_0, Eq. 13
    waypoints_m: [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.04], [-0.06, 0.04]]
    v_max_m_per_s: 0.015
    a_max_m_per_s2: 0.1
  transition: &PaperTransition
    S_f_final: 0.01
    D_final_m: 0.0005
    D_initial_m: 0.05
  gains: &PaperGains           # Table 1
    K_PF: 1.2
    K_Pr: 1000.0
    K_Dr: 60.0
    k_i_Nm_per_rad: 10.0
    d_i: 1.0
    filter_samples: 200
  ft_sensor:
    rate_hz: 1000.0
  control:
    rate_hz: 500.0
  tool:
    spindle_rpm: 11000.0
    disc_diameter_m: 0.125
  wall: &PaperWall
    distance_m: 0.90
    height_m: 0.55

# The same gains on a wall tilted by 5 degrees (pitch about the face's
# horizontal axis). The start pose is the paper's, turned to face the tilted
# wall: the disc 80 mm from it at the first waypoint (SolveToolOnWall).
TiltedWall:
  <<: *Paper
  robot:
    initial_q_deg: [6.48, -25.67, 0.0, 87.51, 13.46, 28.88, -102.4]
  wall:
    <<: *PaperWall
    pitch_deg: 5.0

# The same gains on a wall 5 cm nearer the robot.
NearWall:
  <<: *Paper
  wall:
    <<: *PaperWall
    distance_m: 0.85

# A short run for tests and quick looks: one 3 cm stroke.
Short:
  <<: *Paper
  task:
    <<: *PaperTask
    waypoints_m: [[-0.06, 0.0], [-0.03, 0.0]]
    dwell_s: 1.5
