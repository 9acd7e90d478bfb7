"""python -m grinding.apps.marker_texture: the default marker's texture, into models/."""

from pathlib import Path

from grinding.apps.marker_texture import main
from grinding.config import MarkerConfig
from grinding.model.aruco_marker import EnsureMarkerTexture

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_the_written_texture_shows_the_default_marker(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GRINDING_MODELS_DIR", str(tmp_path))
    assert main([]) == 0
    path = Path(capsys.readouterr().out.strip())
    assert path == tmp_path / MarkerConfig().texture_file and path.is_file()
    assert EnsureMarkerTexture(MarkerConfig()) == path  # the scenario's marker, detected
    original = MODELS / MarkerConfig().texture_file
    assert path.read_bytes() == original.read_bytes()  # the committed one is current


def test_a_texture_that_cannot_be_written_exits_1_and_leaves_nothing(tmp_path, monkeypatch,
                                                                    capsys):
    import grinding.apps.marker_texture as app

    monkeypatch.setenv("GRINDING_MODELS_DIR", str(tmp_path))
    monkeypatch.setattr(app.cv2, "imwrite", lambda *args: False)  # e.g. a full disk
    assert main([]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0]
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_a_folder_in_the_files_place_exits_1_in_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / MarkerConfig().texture_file).mkdir(parents=True)
    monkeypatch.setenv("GRINDING_MODELS_DIR", str(tmp_path))
    assert main([]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0]
