"""ulag.replay and Run.replay: a run's rows replay bit for bit, a custom mode's run is
refused without its Python retargeter and replays with it, bad arguments are refused, and a
recording is refused by a package built without Rerun."""

import os

import pytest

import ulag
from ulag.reference import Nearest as PyNearest

GRID = dict(modes=["nearest", "uar-pf"], shifts_cm=[0, 10], lags_ms=[100], seeds=4)


def test_every_row_replays_bit_for_bit(tmp_path):
    run = ulag.run_grid(ulag.GridSpec(**GRID), ulag.RunOptions(out=str(tmp_path / "run")))
    done = run.replay(limit=None)
    assert len(done) == len(run) == 16
    assert {d["agreement"] for d in done} == {"bit for bit"}
    stored = run.to_pandas().set_index(["mode", "shift_cm", "lag_ms", "seed"])
    for d in done:
        r = d["record"]
        row = stored.loc[(r["mode"], r["shift_cm"], r["lag_ms"], r["seed"])]
        assert (row["outcome"], row["ticks"]) == (r["outcome"], r["ticks"])
    one = ulag.replay(tmp_path / "run", "uar-pf/10/100/3", trace=tmp_path / "traces")
    assert [d["name"] for d in one] == ["uar-pf_10cm_100ms_seed3"]
    assert one[0]["record"]["outcome"] == "guard_fallback"
    assert os.listdir(tmp_path / "traces") == ["uar-pf_10cm_100ms_seed3.csv"]
    picked = ulag.replay(tmp_path / "run", mode="uar-pf", outcome="guard_fallback")
    assert all(d["record"]["outcome"] == "guard_fallback" for d in picked) and picked


def test_a_custom_mode_needs_its_retargeter(tmp_path):
    out = str(tmp_path / "run")
    grid = ulag.GridSpec(modes=["mine"], shifts_cm=[4], lags_ms=[200], seeds=2)
    ulag.run_grid(grid, ulag.RunOptions(out=out, retargeters={"mine": PyNearest()}))
    with pytest.raises(ulag.UlagError, match=r'`mine`.*retargeters=\{"mine": …\}'):
        ulag.replay(out, limit=None)
    done = ulag.replay(out, limit=None, retargeters={"mine": PyNearest()})
    assert [d["agreement"] for d in done] == ["bit for bit"] * 2


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ulag.UlagError, match="no such directory"):
        ulag.replay(tmp_path / "none")
    with pytest.raises(TypeError, match="unexpected keyword arguments: colour"):
        ulag.replay(tmp_path, colour="red")
    with pytest.raises(TypeError, match="not both"):
        ulag.replay(tmp_path, "icp/0/0/0", mode="icp")
    with pytest.raises(ValueError, match="limit"):
        ulag.replay(tmp_path, limit=0)
    with pytest.raises(ValueError, match="Run.replay"):
        ulag.Run({}, {}, {}).replay()


def test_a_recording_needs_a_package_built_with_rerun(tmp_path):
    out = str(tmp_path / "run")
    ulag.run_grid(ulag.GridSpec(modes=["nearest"], shifts_cm=[4], lags_ms=[200], seeds=1),
                  ulag.RunOptions(out=out))
    try:
        ulag.replay(out, rerun=tmp_path / "rrd")
    except ulag.UlagError as e:
        assert "--features rerun" in str(e)
        assert not (tmp_path / "rrd").exists()
    else:
        assert os.listdir(tmp_path / "rrd") == ["nearest_4cm_200ms_seed0.rrd"]


def test_a_conveyor_runs_rows_are_selected_by_speed(tmp_path):
    out = str(tmp_path / "run")
    grid = dict(modes=["nearest"], shifts_cm=[0], seeds=2, speeds_cm_s=[0, 5], period_ms=33.3,
                latencies="fixed:66", updates="every-frame")
    ulag.run_grid(**grid, out=out, config={"motion.travel_m": 0.06})
    done = ulag.replay(out, limit=None, speed_cm_s=5)
    assert [d["record"]["speed_cm_s"] for d in done] == [5.0, 5.0]
    assert {d["agreement"] for d in done} == {"bit for bit"}
    one = ulag.replay(out, "nearest/0/0/1", speed_cm_s=0)
    assert [(d["record"]["seed"], d["record"]["speed_cm_s"]) for d in one] == [(1, 0.0)]
    with pytest.raises(ulag.UlagError, match=r"one per belt speed of the run; name it too \(speed_cm_s: 0, 5\)"):
        ulag.replay(out, "nearest/0/0/1")
    with pytest.raises(ulag.UlagError, match=r"no episode matches speed_cm_s=7 .*speeds_cm_s 0, 5"):
        ulag.replay(out, speed_cm_s=7)
