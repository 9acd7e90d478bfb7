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
# horizontal axis). The start pose is solved, as for every scenario that
# omits robot.initial_q_deg: the disc task.start_distance_m (80 mm) in front
# of the first waypoint, facing the wall.
TiltedWall:
  <<: *Paper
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

# The paper's controller as printed (our reading, grinding/config/scenario.py
# documents each switch): Table 1's gains, Eq. 8 on the wrist centre h_c, Eq. 7
# with F_d itself (no matched filter, no force damping), Eq. 13's ramp from
# t_impact (S_f reaching 1, on the measured D_wall), the approach at the
# path's speed, Eq. 14 with fixed wrist setpoints (the start pose's), no
# wrist-moment compensation. The paper has no safety supervisor: it only
# records what it would trip on, so the run goes to its end whatever happens.
# It may miss the bounds the default meets; the README's status and
# benchmarks/ablation.md say how.
PaperAsPrinted:
  <<: *Paper
  gains:
    <<: *PaperGains
    position_point: wrist
    force_damping_Ns_per_m: 0.0
    approach_damping: false
    force_feedback: eq7
    force_ramp_start: latch
    wrist_moment_compensation: false
    wrist_setpoint: initial
    wrist_setpoint_lead: false
  transition:
    <<: *PaperTransition
    contact_latch: false
    distance_filter_time_s: 0.0
    approach_schedule: false
  safety:
    enabled: false

# A wall the controller does not know exactly: the real wall is pitched by
# 3 degrees, the controller is told it is flat (as from a CAD model): its
# force direction, wrist setpoints and geometric D_wall are the flat wall's,
# and only the compliant wrist can turn the disc onto the real wall.
# The controller is told the wall is flat to within 3.5 deg, so its disc may
# touch with the rim R sin(3.5 deg) = 3.8 mm before its face: the approach
# creeps from 4 mm (transition.creep_distance_m).
UnknownTilt:
  <<: *Paper
  transition:
    <<: *PaperTransition
    creep_distance_m: 0.004
  wall_deviation:
    pitch_deg: 3.0
