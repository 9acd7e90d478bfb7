"""What each tool writes into its folder: what makes a folder "hold" its earlier outputs.

Each console script holds its output folder for one run
(grinding.config.outputs.RunFolder) and refuses one that holds what it
writes (the sets below) unless ``--overwrite``, which removes those files,
and only those: a user's own files in the folder stay. A sweep's or a
bench's point folders are run folders inside theirs.
"""

from grinding.config.outputs import Outputs

# grinding-replay's folder (replay/ beside an LCM log by default).
REPLAY_OUTPUTS = Outputs(files=("metrics.json", "log.npz", "fig*.png"))
# A grinding-sim run: the direct run, and on the hardware path also lcm.log,
# the spooled signals and grinding-replay's replay/ beside the log;
# stderr.txt is a sweep's record of a run that failed to start.
RUN_OUTPUTS = Outputs(
    files=("scenario.yaml", "metrics.json", "log.npz", "fig*.png", "replay.html", "lcm.log",
           "camera_calibration.yaml", "stderr.txt"),
    folders=((".signals", None), ("replay", REPLAY_OUTPUTS)))
# grinding-sweep: the spec, the rows, the report and one run folder per point.
SWEEP_OUTPUTS = Outputs(files=("spec.yaml", "results.csv", "results.md"),
                        folders=(("point-*", RUN_OUTPUTS),))
# grinding-bench: the comparison's and the cost's results, its runs under runs/.
BENCH_OUTPUTS = Outputs(files=("results.md", "results.json", "impact_vs_speed.png"),
                        folders=(("runs", Outputs(files=("results.csv",),
                                                  folders=(("*", RUN_OUTPUTS),))),))
# grinding-bench --ablation.
ABLATION_OUTPUTS = Outputs(files=("ablation.md", "ablation.json"))
# grinding-bench --impact.
IMPACT_OUTPUTS = Outputs(files=("impact.md", "impact.json", "impact.png"))
# grinding-faults' report (its runs: grinding.evaluation.fault_matrix.FAULT_RUNS).
FAULTS_OUTPUTS = Outputs(files=("faults.md", "faults.json"))


def Joined(*sets: Outputs) -> Outputs:
    """The union of several tools' outputs (two tools writing into one folder)."""
    return Outputs(files=tuple(f for s in sets for f in s.files),
                   folders=tuple(f for s in sets for f in s.folders))
