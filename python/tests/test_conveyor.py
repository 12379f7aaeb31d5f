"""The conveyor in the Python API: ``GridSpec(speeds_cm_s=…)`` and ``run_grid`` take a value or
a list, checked on construction; the speeds reach ``episodes.csv`` (``speed_cm_s``,
``conveyor_dir_rad``, the contact columns) and the summaries; a config's ``motion.*`` keys
give the default speed and the travel, and ``run_episode`` reads them."""

import math

import numpy as np
import pytest

import ulag

MOVING = dict(
    modes=["nearest"],
    shifts_cm=[0, 2],
    lags_ms=[0],
    speeds_cm_s=[0, 5],
    seeds=2,
    config={"motion.travel_m": 0.06},
    backend="cpu",
)


def test_speeds_take_a_value_or_a_list_and_default_to_the_config():
    assert ulag.GridSpec().speeds_cm_s is None
    assert ulag.GridSpec(speeds_cm_s=5).speeds_cm_s == (5.0,)
    assert ulag.GridSpec(speeds_cm_s=np.array([0, 2])).speeds_cm_s == (0.0, 2.0)
    s = ulag.GridSpec(speeds_cm_s=[0, 2.5])
    assert eval(repr(s), {"GridSpec": ulag.GridSpec}) == s


@pytest.mark.parametrize(
    "kw, exc, needle",
    [
        (dict(speeds_cm_s="5"), TypeError, "speeds_cm_s must be a number or a list of numbers, not str"),
        (dict(speeds_cm_s=-1), ulag.UlagError, "-1 is out of range: expected a conveyor speed in 0 ..= 50 cm/s"),
        (dict(speeds_cm_s=float("nan")), ulag.UlagError, "NaN is out of range"),
        (dict(speeds_cm_s=[2, 2]), ulag.UlagError, "2 is given twice"),
    ],
)
def test_bad_speeds_are_refused_naming_the_argument(kw, exc, needle):
    with pytest.raises(exc) as info:
        ulag.GridSpec(**kw)
    assert needle in str(info.value) and "speeds_cm_s" in str(info.value), str(info.value)


def test_a_moving_grid_runs_its_speeds_into_the_rows(tmp_path):
    run = ulag.run_grid(out=tmp_path / "run", **MOVING)
    rows = run.episodes
    speeds = rows["speed_cm_s"]
    assert sorted(set(speeds.tolist())) == [0.0, 5.0] and len(speeds) == 8
    still = speeds == 0.0
    assert np.isnan(rows["conveyor_dir_rad"][still]).all()
    assert not np.isnan(rows["conveyor_dir_rad"][~still]).any()
    offset = rows["contact_offset_mm"]
    both = np.hypot(rows["contact_dx_mm"], rows["contact_dy_mm"])
    touched = ~np.isnan(offset)
    assert touched.any() and np.allclose(offset[touched], both[touched])
    summary = (tmp_path / "run" / "summary.csv").read_text().splitlines()
    assert "speed_cm_s" in summary[0].split(",")


def test_a_belt_that_could_leave_the_reach_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(out=tmp_path / "x", **dict(MOVING, config={"motion.travel_m": 0.15}))
    assert "motion.travel_m" in str(info.value), str(info.value)
    assert not (tmp_path / "x" / "episodes.csv").exists()


def test_run_episode_reads_the_configs_motion():
    cfg = {"motion.speed_m_s": 0.05, "motion.travel_m": 0.06}
    out = ulag.run_episode("nearest", 2.0, 0.0, seed=1, config=cfg)
    r = out["record"]
    assert r["speed_cm_s"] == 5.0 and not math.isnan(r["conveyor_dir_rad"])
    t = out["trace"]
    moved = math.hypot(t["cube_x"][20] - t["cube_x"][0], t["cube_y"][20] - t["cube_y"][0])
    assert abs(moved - 0.05 * 0.2) < 1e-9, moved
    still = ulag.run_episode("nearest", 2.0, 0.0, seed=1)["record"]
    assert still["speed_cm_s"] == 0.0 and math.isnan(still["conveyor_dir_rad"])
