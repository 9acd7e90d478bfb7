"""grinding.evaluation.run: one scenario run, its log, metrics and record."""

import json

import numpy as np
import pytest

from grinding.config import LoadScenario


@pytest.mark.parametrize("error", [RuntimeError("diverged: the contact solver failed"),
                                   KeyboardInterrupt()])
def test_a_run_that_dies_still_writes_its_record(tmp_path, monkeypatch, error):
    """A failing simulation or an interrupt: metrics.json and log.npz are written first."""
    import grinding.evaluation.run as run

    class DyingSimulator(run.Simulator):
        """Dies in its monitor once past 0.25 s (inside the run's one AdvanceTo)."""

        def set_monitor(self, monitor):
            def dying(context):
                if context.get_time() > 0.25:
                    raise error
                return monitor(context)
            super().set_monitor(dying)

    monkeypatch.setattr(run, "Simulator", DyingSimulator)
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    out = tmp_path / "run"
    if isinstance(error, KeyboardInterrupt):
        with pytest.raises(KeyboardInterrupt):
            run.RunScenario(s, out_dir=out, replay=False, figures=False, progress=False,
                            duration_s=1.0)
    else:
        m, _ = run.RunScenario(s, out_dir=out, replay=False, figures=False, progress=False,
                               duration_s=1.0)
        assert m["failure"] == "RuntimeError: diverged: the contact solver failed"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["failure"]
    assert metrics["ended"] == ("SIGINT" if isinstance(error, KeyboardInterrupt) else "error")
    assert 0.25 < metrics["sim_time_s"] <= 0.252  # the step that passed 0.25 s
    log = np.load(out / "log.npz")
    assert log["t"][-1] == pytest.approx(0.25) and log["safety_status"].shape[1] == 6
