"""The removal map of closed-loop runs: a short raster against the process study's bounds."""

import json
import math

import numpy as np
import pytest
import yaml

from grinding.config import LoadScenario
from grinding.config.paths import ModelsDir
from grinding.diagrams.station import MakeGrindingStation
from grinding.evaluation.figures import REMOVAL_FIGURE, REMOVAL_LOG_KEYS
from grinding.evaluation.run import RunScenario

SPEC = yaml.safe_load((ModelsDir().parent / "benchmarks" / "process.yaml").read_text())
# A short raster of the study (benchmarks/process.yaml): its patch's corner, its
# passes' length, 80 N, a step-over of a quarter of the disc's diameter, at the
# study's fastest speed (30 mm/s), but two passes instead of five: 21 s simulated.
SHORT_RASTER = ["camera.enabled=false", "task.waypoints_m=null",
                "task.raster.origin_m=[-0.1, -0.05]", "task.raster.size_m=[0.2, 0.03125]",
                "task.raster.step_over_m=0.03125", "task.v_max_m_per_s=0.03"]


@pytest.fixture(scope="module")
def raster_run(tmp_path_factory):
    s = LoadScenario(overrides=SHORT_RASTER)
    out = tmp_path_factory.mktemp("raster")
    metrics, log = RunScenario(s, out_dir=out, replay=False, progress=False)
    return s, metrics, log, out


@pytest.mark.slow
def test_a_short_raster_meets_the_process_studys_bounds(raster_run):
    _, m, _, _ = raster_run
    assert m["completed"]
    bounds = SPEC["bounds"]
    assert m["removal_coverage_fraction"] >= bounds["removal_coverage_fraction"]["min"]
    assert m["removal_uniformity"] <= bounds["removal_uniformity"]["max"]
    assert m["removal_depth_mean_um"] > 5.0 and m["removal_outside_grid_mm3"] == 0.0


@pytest.mark.slow
def test_the_removed_volume_times_e_c_is_the_grinding_energy(raster_run):
    s, m, _, _ = raster_run
    e_c = s.wall.specific_grinding_energy_J_per_mm3
    assert m["grinding_energy_J"] > 1000.0  # it ground: about 770 W at 80 N
    assert m["removed_volume_mm3"] * e_c == pytest.approx(m["grinding_energy_J"], rel=0.02)
    # The removal rate is the drag's power over e_c: c F (2/3 R) w / e_c.
    w = s.tool.spindle_rpm * 2 * math.pi / 60
    even = s.tool.tangential_force_coefficient * s.task.force_N * s.tool.disc_diameter_m / 3 * w
    assert m["removal_rate_mm3_per_s"] == pytest.approx(even / e_c, rel=0.2)


@pytest.mark.slow
def test_every_run_writes_the_map_and_fig12(raster_run):
    _, m, log, out = raster_run
    assert (out / REMOVAL_FIGURE).is_file()
    saved = np.load(out / "log.npz")
    for key in REMOVAL_LOG_KEYS:
        assert key in saved, key
    np.testing.assert_array_equal(saved["removal_depth_m"], log["removal_depth_m"])
    written = json.loads((out / "metrics.json").read_text())
    assert written["removed_volume_mm3"] == pytest.approx(m["removed_volume_mm3"])
    assert written["removal_estimated"] is False
    # The map lies in the real wall's frame; its depth is where the disc went.
    depth = saved["removal_depth_m"]
    assert depth.max() > 0 and depth[saved["removal_region"]].mean() > depth.mean()


@pytest.mark.slow
def test_the_station_exports_the_map_and_the_switch_turns_it_off(tmp_path):
    s = LoadScenario(overrides=["camera.enabled=false"])
    station = MakeGrindingStation(s)
    removal = station.GetSubsystemByName("material_removal")
    assert station.GetOutputPort("true_removal_depth_m").size() == removal.grid().size
    assert station.HasOutputPort("true_process_power_W")
    off = LoadScenario(overrides=["camera.enabled=false", "removal.enabled=false"])
    assert not MakeGrindingStation(off).HasOutputPort("true_removal_depth_m")
    m, log = RunScenario(off, out_dir=tmp_path, replay=False, progress=False, duration_s=0.2)
    assert "removal_depth_m" not in log and math.isnan(m["removed_volume_mm3"])
    assert not (tmp_path / REMOVAL_FIGURE).exists() and (tmp_path / "fig11_zmp.png").is_file()
