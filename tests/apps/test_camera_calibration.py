"""python -m grinding.apps.camera_calibration: the simulated camera's calibration file."""

import numpy as np

from grinding.apps.camera_calibration import main
from grinding.config import LoadScenario
from grinding.perception.camera_calibration import LoadCalibration, SimulatedCameraCalibration


def test_the_written_file_loads_back_as_the_simulated_calibration(tmp_path, capsys):
    out = tmp_path / "cam.xml"
    assert main([str(out), "--set", "camera.width=1280", "--set", "camera.height=960"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    camera = LoadScenario(overrides=["camera.width=1280", "camera.height=960"]).camera
    expected = SimulatedCameraCalibration(camera)
    loaded = LoadCalibration(out, (1280, 960))
    np.testing.assert_allclose(loaded.camera_matrix, expected.camera_matrix)
    np.testing.assert_allclose(loaded.distortion_coefficients,
                               expected.distortion_coefficients)


def test_a_bad_field_is_one_line_and_exit_2(tmp_path, capsys):
    assert main([str(tmp_path / "c.yaml"), "--set", "camera.widht=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "camera.widht" in err[0]
    assert not (tmp_path / "c.yaml").exists()
