"""grinding.config.paths: where the model files live."""

from pathlib import Path

from grinding.config.paths import ModelsDir, ResolveModelPath

ROOT = Path(__file__).resolve().parents[2]


def test_the_models_folder_is_the_repositorys_unless_the_environment_names_one(
        monkeypatch, tmp_path):
    monkeypatch.delenv("GRINDING_MODELS_DIR", raising=False)
    assert ModelsDir() == ROOT / "models"
    assert (ModelsDir() / "scenarios" / "grinding.scenarios.yaml").is_file()
    monkeypatch.setenv("GRINDING_MODELS_DIR", str(tmp_path))
    assert ModelsDir() == tmp_path


def test_a_model_path_is_made_absolute_and_an_absolute_one_is_kept(monkeypatch, tmp_path):
    monkeypatch.setenv("GRINDING_MODELS_DIR", str(tmp_path))
    assert ResolveModelPath("robot/arm.urdf") == tmp_path / "robot" / "arm.urdf"
    assert ResolveModelPath("/elsewhere/x.sdf") == Path("/elsewhere/x.sdf")
