"""Tests of grinding.evaluation.figures: the nine PNG result figures (paper Figs. 3-11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.image import imread

from grinding.evaluation.figures import FIGURE_FILES, LOG_KEYS, OPTIONAL_LOG_KEYS, MakeFigures

N = 2000


def _Rotation() -> np.ndarray:
    """A wall frame: Px along world y, Py up (world z), Pz the outward normal (world -x)."""
    return np.array([[0.0, 0.0, -1.0],
                     [1.0, 0.0, 0.0],
                     [0.0, 1.0, 0.0]])


def _SyntheticLog(*, contact: bool = True, seed: int = 0) -> dict[str, np.ndarray]:
    """A plausible approach-then-grind run of 20 s; no contact if ``contact`` is False."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, N)
    R_WP = _Rotation()
    p_WP = np.array([0.8, 0.0, 0.5])
    t_contact = 5.0 if contact else math.inf

    # Desired path in P: approach along -z to the wall, then sweep along x.
    z_d = np.where(t < t_contact, 0.05 * np.clip(1.0 - t / 5.0, 0.0, 1.0), -0.002)
    x_d = np.where(t > 6.0, 0.015 * (t - 6.0), 0.0)
    y_d = 0.01 * np.sin(0.2 * t)
    r_d_P = np.column_stack([x_d, y_d, z_d])
    p_P = r_d_P + np.column_stack([
        0.001 * np.sin(t), 0.01 * np.tanh(t - 5.0), np.where(t > t_contact, 0.002, 0.0)])
    r_d_dot_P = np.gradient(r_d_P, t, axis=0)
    v_P = np.gradient(p_P, t, axis=0)

    def to_world(x_P, point=True):
        return x_P @ R_WP.T + (p_WP if point else 0.0)

    in_contact = t >= t_contact
    F_d = np.where(in_contact, 80.0, 0.0)
    F_contact = np.where(in_contact, 80.0 * (1.0 - np.exp(-(t - 5.0) / 0.3)), 0.0)
    F_raw = F_contact + np.where(in_contact, rng.normal(0.0, 15.0, N), rng.normal(0.0, 1.0, N))
    kernel = np.ones(50) / 50
    F_filtered = np.convolve(F_raw, kernel, mode="same")
    F_cmd = F_d + 1.2 * (F_d - F_filtered)
    S_f = np.exp(-3.0 * np.clip(5.0 - t, 0.0, None))
    ft_force_S = np.column_stack([
        0.3 * F_raw + rng.normal(0.0, 2.0, N), 0.1 * F_raw, -F_raw])
    ft_torque_S = 0.05 * ft_force_S[:, [1, 0, 2]]
    tau_wrist = np.column_stack([0.5 * np.sin(t), 0.3 * np.cos(t)]) * in_contact[:, None]
    zmp_T = np.column_stack([0.03 * np.cos(t), 0.02 * np.sin(1.3 * t)])
    zmp_T[:: 97] *= 3.0  # A few samples outside the 62.5 mm disc.
    zmp_T[~in_contact] = np.nan
    return {
        "t": t,
        "r_d": to_world(r_d_P),
        "r_d_dot": to_world(r_d_dot_P, point=False),
        "p": to_world(p_P),
        "v": to_world(v_P, point=False),
        "R_WP": R_WP,
        "p_WP": p_WP,
        "F_d": F_d,
        "F_filtered": F_filtered,
        "F_raw": F_raw,
        "F_contact": F_contact,
        "F_cmd": F_cmd,
        "S_f": S_f,
        "S_v": 1.0 - S_f,
        "ft_force_S": ft_force_S,
        "ft_torque_S": ft_torque_S,
        "tau_wrist": tau_wrist,
        "tau_wrist_external": 0.8 * tau_wrist,
        "zmp_T": zmp_T,
        "disc_radius": np.asarray(0.0625),
    }


METRICS = {
    "first_contact_time_s": 5.0,
    "impact_time_s": 5.01,
    "grinding_start_s": 6.0,
    "grinding_end_s": 19.0,
}
NO_METRICS = dict.fromkeys(METRICS, math.nan)


def _AssertImages(paths, out_dir) -> None:
    assert paths == [out_dir / name for name in FIGURE_FILES]
    for path in paths:
        assert path.is_file(), path
        with open(path, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", path
        image = imread(path)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, path
        assert float(np.std(image[..., :3])) > 0.02, f"{path} looks blank"


def test_writes_nine_figures_in_order(tmp_path):
    out_dir = tmp_path / "figs"  # Does not exist yet.
    paths = MakeFigures(_SyntheticLog(), METRICS, out_dir)
    assert len(paths) == 9
    _AssertImages(paths, out_dir)
    # ~ (8, 5) in at ~110 dpi.
    height, width = imread(paths[0]).shape[:2]
    assert 700 <= width <= 1000 and 450 <= height <= 650


def test_run_without_contact(tmp_path):
    log = _SyntheticLog(contact=False)
    assert np.all(np.isnan(log["zmp_T"]))
    del log["tau_wrist_external"]  # Optional.
    paths = MakeFigures(log, NO_METRICS, tmp_path)
    _AssertImages(paths, tmp_path)


def test_nan_samples_and_empty_metrics(tmp_path):
    log = _SyntheticLog()
    for key in ("F_raw", "F_filtered", "p", "v", "tau_wrist"):
        log[key] = np.array(log[key], copy=True)
        log[key][100:300] = np.nan
    paths = MakeFigures(log, {}, tmp_path)
    _AssertImages(paths, tmp_path)


def test_missing_key_raises_naming_it(tmp_path):
    log = _SyntheticLog()
    del log["F_raw"]
    del log["zmp_T"]
    with pytest.raises(KeyError, match="F_raw") as info:
        MakeFigures(log, METRICS, tmp_path)
    assert info.value.args[0] == "F_raw"  # The first missing one, in LOG_KEYS order.
    assert not list(tmp_path.iterdir())


def test_log_keys_documented():
    import grinding.evaluation.figures as figures

    assert isinstance(LOG_KEYS, tuple) and len(LOG_KEYS) == len(set(LOG_KEYS))
    assert "tau_wrist_external" not in LOG_KEYS
    for key in LOG_KEYS + OPTIONAL_LOG_KEYS:
        assert f"``{key}``" in figures.__doc__, key


def test_wrong_shape_raises(tmp_path):
    log = _SyntheticLog()
    log["p"] = log["p"][:, :2]
    with pytest.raises(ValueError, match="'p'"):
        MakeFigures(log, METRICS, tmp_path)


def test_fig11_counts_the_metrics_window_as_the_metric_does():
    """Fig. 11 plots the grinding window's samples and states the metric's share: free-space
    F/T noise far off the disc (before the touch-down) neither counts nor zooms the axes out."""
    from matplotlib.figure import Figure

    from grinding.evaluation.figures import _Fig11Zmp, _Validate
    from grinding.evaluation.metrics import InsideShare

    log = _SyntheticLog()
    t = log["t"]
    ft = log["zmp_T"].copy()
    ft[t < 5.0] = [1.9, -1.2]  # a free-space F/T "ZMP", metres off
    ft[(t > 10.0) & (t < 12.0)] = [0.07, 0.0]  # at the rim, outside, while grinding
    log["zmp_ft_T"] = ft
    window = (6.0, 19.0)
    fig = Figure()
    _Fig11Zmp(fig, _Validate(log), window)
    ax = fig.axes[0]
    in_window = (t >= window[0]) & (t <= window[1])
    share = InsideShare(ft[in_window], 0.0625)
    assert 0.8 < share < 0.95  # the rim's two seconds, and the disc's other 3x samples
    assert f"ZMP from the F/T wrench: {100 * share:.1f} % inside" in ax.get_title()
    assert f"{100 * InsideShare(ft, 0.0625):.1f} %" not in ax.get_title()  # the whole run's
    assert ax.get_xlim()[1] == pytest.approx(1.15 * 62.5)  # the disc, not the free space
