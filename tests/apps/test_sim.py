"""Bad input to ``grinding-sim``: one clear line naming the field, exit code 2, no output.

Each row is an argv for grinding.apps.sim.main and a piece of the one stderr line
it must print (the field or option at fault). Nothing may be written into
--out: no metrics.json that could pass for a run.
"""

import pytest

from grinding.apps.sim import main

SHORT = ["--scenario-name", "Short", "--quiet", "--no-replay"]


def _files(tmp_path):
    """Bad files: garbage bytes, invalid YAML, a URDF that is not one."""
    garbage = tmp_path / "garbage.yaml"
    garbage.write_bytes(b"\xff\xfe\x00\x81 not text")
    invalid = tmp_path / "invalid.yaml"
    invalid.write_text("Paper: [unclosed\n")
    urdf = tmp_path / "broken.urdf"
    urdf.write_text("<robot name='x'><link name='a'>")
    not_a_dir = tmp_path / "a_file"
    not_a_dir.write_text("")
    return {"garbage": garbage, "invalid": invalid, "urdf": urdf, "file": not_a_dir}


CASES = [
    # Gains and the transition.
    ("negative K_Pr", ["--set", "gains.K_Pr=-5"], "gains.K_Pr"),
    ("negative K_PF", ["--set", "gains.K_PF=-1.2"], "gains.K_PF"),
    ("negative wrist stiffness", ["--set", "gains.k_i_Nm_per_rad=-10"], "gains.k_i_Nm_per_rad"),
    ("negative force damping", ["--set", "gains.force_damping_Ns_per_m=-1"],
     "gains.force_damping_Ns_per_m"),
    ("compensation fraction 0", ["--set", "gains.wrist_moment_compensation_fraction=0"],
     "gains.wrist_moment_compensation_fraction"),
    ("compensation fraction 1.5", ["--set", "gains.wrist_moment_compensation_fraction=1.5"],
     "gains.wrist_moment_compensation_fraction"),
    ("S_f_final = 0", ["--set", "transition.S_f_final=0"], "transition.S_f_final"),
    ("S_f_final = 1.5", ["--set", "transition.S_f_final=1.5"], "transition.S_f_final"),
    ("D_final >= D_initial", ["--set", "transition.D_final_m=0.05"], "transition.D_final_m"),
    ("D_final > D_initial", ["--set", "transition.D_initial_m=0.0001"], "transition.D_final_m"),
    # The path.
    ("waypoint off the wall", ["--set", "task.waypoints_m=[[-0.06, 0.0], [0.6, 0.0]]"],
     "task.waypoints_m[1]"),
    ("waypoint out of reach", ["--set", "wall.distance_m=1.6"], "task.waypoints_m[0]"),
    ("force the joints cannot produce", ["--set", "task.force_N=3000"], "task.force_N"),
    ("force the wrist cannot hold on a soft wall", ["--set", "wall.hydroelastic_modulus_Pa=1e5"],
     "'gains.k_i_Nm_per_rad'"),
    ("compliant disc on a compliant wall", ["--set", "tool.disc_hydroelastic=compliant"],
     "'wall.hydroelastic'"),
    ("negative speed", ["--set", "task.v_max_m_per_s=-0.01"], "task.v_max_m_per_s"),
    # The start pose: singular, beyond the supervisor's joint range, at the wall.
    ("singular start (arm straight up)", ["--set", "robot.initial_q_deg=[0,0,0,0,0,0,0]"],
     "'robot.initial_q_deg': the start pose is singular"),
    ("singular start (elbow near straight)",
     ["--set", "robot.initial_q_deg=[6.49,-23.81,0.0,1.0,19.33,19.96,-108.24]"],
     "'robot.initial_q_deg': the start pose is singular"),
    ("start within the joint-limit margin",
     ["--set", "robot.initial_q_deg=[6.49,-23.81,0.0,119.5,19.33,19.96,-108.24]"],
     "'robot.initial_q_deg[3]'"),
    ("start beyond the wall", ["--set", "wall.distance_m=0.7", "--set",
                                "robot.initial_q_deg=[6.49,-23.81,0.0,85.11,19.33,19.96,-108.24]"],
     "'robot.initial_q_deg': the disc starts"),
    ("negative --meshcat-wait", ["--meshcat-wait", "-1"], "--meshcat-wait"),
    ("Meshcat on the LCM interface", ["--meshcat", "--set", "hardware.interface=lcm"],
     "--meshcat"),
    # Names.
    ("unknown controller", ["--controller", "pid"], "--controller"),
    ("unknown distance source", ["--distance", "sonar"], "--distance"),
    ("unknown fault", ["--fault", "gremlins"], "unknown fault 'gremlins'"),
    ("unknown fault parameter", ["--fault", "wall_bump:size=3"], "'size' of wall_bump"),
    ("fault value not a number", ["--fault", "wall_bump:depth_m=deep"], "wall_bump.depth_m"),
    ("camera fault without the camera", ["--fault", "marker_lost"], "--distance camera"),
    ("unknown field", ["--set", "gains.KPr=5"], "gains.KPr"),
    ("wrong type", ["--set", "gains.K_Pr=fast"], "gains.K_Pr"),
    ("unknown scenario", ["--scenario-name", "Nowhere"], "scenario 'Nowhere'"),
    ("unknown safety field", ["--set", "safety.max_force=100"], "safety.max_force"),
    ("F_max below F_final", ["--set", "safety.max_force_ratio=0.8"], "safety.max_force_ratio"),
    # Files.
    ("missing scenario file", ["--scenario", "/nonexistent/grinding.yaml"], "scenario file"),
    ("unreadable scenario file", ["--scenario", "{garbage}"], "unreadable"),
    ("scenario file not YAML", ["--scenario", "{invalid}"], "not valid YAML"),
    ("missing model file", ["--set", "robot.model_file=/nonexistent/lwr.urdf"],
     "robot.model_file"),
    ("unreadable model file", ["--set", "robot.model_file={urdf}"], "robot.model_file"),
    ("missing marker texture", ["--set", "wall.marker.texture_file=textures/none.png"],
     "wall.marker.texture_file"),
    ("missing camera calibration", ["--distance", "camera", "--set",
                                    "camera.calibration_file=/nonexistent/cam.yaml"],
     "calibration"),
    # Options.
    ("negative duration", ["--duration", "-1"], "--duration"),
    ("duration not a number", ["--duration", "long"], "--duration"),
    ("--out is a file", ["--out", "{file}"], "--out"),
    ("unknown option", ["--speed", "3"], "--speed"),
]


@pytest.mark.parametrize("name, argv, field", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_naming_the_field_and_exit_2(tmp_path, capsys, name, argv,
                                                            field):
    files = _files(tmp_path)
    argv = [a.format(**files) for a in argv]
    out = tmp_path / "run"
    if "--out" not in argv:
        argv = argv + ["--out", str(out)]
    code = _main(SHORT + argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, (name, captured.err)
    assert len(lines) == 1, lines
    assert field in lines[0], lines[0]
    assert lines[0].startswith("grinding-sim: error: ")
    assert "Traceback" not in captured.err
    assert not (out / "metrics.json").exists() and not (out / "log.npz").exists()
    assert captured.out == ""


def _main(argv) -> int:
    """main's exit code; argparse's own errors (choices, types, options) exit via SystemExit."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.slow
def test_a_wall_pitched_minus_5_deg_is_refused_for_the_wrist_singularity(tmp_path, capsys):
    """The refusal used to say "out of the arm's reach", though the disc reaches every point
    there: the continued solution flips the wrist through q6 = 0."""
    out = tmp_path / "run"
    assert main(["--quiet", "--set", "wall.pitch_deg=-5", "--out", str(out)]) == 2  # Paper
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("grinding-sim: error: scenario field 'task.waypoints_m': between "
                           "waypoints 2 and 3, at (0.000, 0.040) on the wall, the path passes "
                           "through the wrist's singularity, not out of reach")
    assert "out of the arm's reach" not in line
    assert "joint 6 comes to 1.1 deg (joints 5 and 7 aligned)" in line
    for change in ("wall.yaw_deg", "robot.locked_joint_angle_deg", "wall.pitch_deg"):
        assert change in line
    # What it says passes does pass (and a change it does not name does not).
    passing = line.split("of these, ")[1].split(", ")
    assert "robot.locked_joint_angle_deg=20" in passing and "wall.pitch_deg=-3" in passing
    assert "wall.pitch_deg=-7" not in passing
    from grinding.config import LoadScenario
    from grinding.model.reach import CheckPathReachable

    for change in ("robot.locked_joint_angle_deg=20", "wall.pitch_deg=-3"):
        CheckPathReachable(LoadScenario(overrides=["wall.pitch_deg=-5", change]))
    assert not out.exists()
