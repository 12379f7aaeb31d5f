"""The camera axes of ``ulag.GridSpec`` and ``run_grid`` (``period_ms``, ``latencies``,
``updates``, ``drop_prob``, ``hold_prob``): each a value or a list, checked on construction
in the words of the Python API, run into ``episodes.csv``'s camera columns, typed when read
back; a config's ``stream.*`` keys give the axes a spec leaves out."""

import numpy as np
import pytest

import ulag

STREAM = dict(
    modes=["nearest"],
    shifts_cm=[0],
    period_ms=33.3,
    latencies=["fixed:66", "uniform:100:250"],
    updates=["once", "every-frame"],
    drop_prob=0.02,
    hold_prob=[0.1],
    seeds=2,
)


def speaks_python(msg):
    for foreign in ["--", "::", "GridOptions", "Model", "GridSpec {"]:
        assert foreign not in msg, f"{foreign!r} in: {msg}"


def test_camera_axes_take_a_value_or_a_list_and_default_to_the_config():
    spec = ulag.GridSpec()
    assert (spec.period_ms, spec.latencies, spec.updates, spec.drop_prob, spec.hold_prob) == (
        None, None, None, None, None,
    )
    assert spec.lags_ms == (0.0, 100.0, 200.0, 300.0, 400.0)
    s = ulag.GridSpec(**STREAM)
    assert s.period_ms == (33.3,) and s.drop_prob == (0.02,) and s.hold_prob == (0.1,)
    assert s.latencies == ("fixed:66", "uniform:100:250") and s.updates == ("once", "every-frame")
    assert s.lags_ms == (0.0,), "a stream's grid has lag 0"
    assert eval(repr(s), {"GridSpec": ulag.GridSpec}) == s
    # Latency specs are held in their canonical spelling.
    assert ulag.GridSpec(period_ms=[33.3], latencies="fixed:66.0").latencies == ("fixed:66",)
    assert ulag.GridSpec(latencies="fixed:66").lags_ms == (0.0,)
    assert ulag.GridSpec(period_ms=np.array([0, 50])).period_ms == (0.0, 50.0)


@pytest.mark.parametrize(
    "kw, exc, needle",
    [
        (dict(period_ms="33.3"), TypeError, "period_ms must be a number or a list of numbers, not str"),
        (dict(period_ms=True), TypeError, "period_ms must be a number or a list of numbers, not the bool"),
        (dict(drop_prob=[0, "0.1"]), TypeError, "drop_prob[1] must be a real number, not str"),
        (dict(latencies=[66]), TypeError, "latencies[0] must be a latency spec (a str), not int"),
        (dict(updates=3), TypeError, "updates must be one update policy or a list of update policies, not int 3"),
        (dict(latencies="gamma:1:2", period_ms=33.3), ValueError,
         "(latencies=…): latency `gamma:1:2`: expected fixed:MS, uniform:MIN:MAX"),
        (dict(latencies="uniform:250:100", period_ms=33.3), ValueError, "MIN ≤ MAX, not 250 > 100"),
        (dict(latencies="lognormal:100:0", period_ms=33.3), ValueError, "SIGMA"),
        (dict(latencies="empirical:/no/such.csv", period_ms=33.3), ValueError,
         "expected a readable CSV file of latencies in ms"),
        (dict(updates="twice", period_ms=33.3), ValueError,
         '(updates=…): update policy "twice" is unknown: expected "once" or "every-frame"'),
        (dict(drop_prob=1.0, period_ms=33.3), ulag.UlagError,
         "(drop_prob=…): 1 is out of range: expected a probability in [0, 1)"),
        (dict(hold_prob=float("nan"), period_ms=33.3), ulag.UlagError, "(hold_prob=…): NaN is out of range"),
        (dict(period_ms=-1), ulag.UlagError, "(period_ms=…): -1 is out of range: expected 0 (on demand)"),
        (dict(period_ms=33.33333), ulag.UlagError,
         "(period_ms=…): 33.33333 is not a whole number of microseconds; give periods to at most 3 decimals"),
        (dict(period_ms=[33.3, 33.3]), ulag.UlagError, "(period_ms=…): 33.3 is given twice; give each period once"),
        (dict(period_ms=33.3, latencies=["fixed:66", "fixed:66.0"]), ulag.UlagError,
         "(latencies=…): fixed:66 is given twice"),
        (dict(period_ms=0, latencies="fixed:66"), ulag.UlagError,
         "(latencies=…): fixed:66 needs a camera stream, and period_ms holds 0"),
        (dict(period_ms=0, updates="every-frame"), ulag.UlagError, "(updates=…): every-frame needs a camera stream"),
        (dict(period_ms=[0, 33.3], drop_prob=0.1), ulag.UlagError, "(drop_prob=…): 0.1 needs a camera stream"),
        (dict(period_ms=33.3, lags_ms=[0, 100]), ulag.UlagError,
         "(lags_ms=…): lag 100 ms with period_ms=33.3"),
        (dict(period_ms=33.3, latencies=["fixed:1", "fixed:2", "fixed:3"], updates=["once", "every-frame"],
              seeds=400_000), ulag.UlagError,
         "(seeds=400000): 5 modes × 6 shifts × 1 lags × 3 latencies × 2 update policies × 400000 seeds"),
    ],
)
def test_camera_arguments_are_refused_naming_the_argument(kw, exc, needle):
    for call, caller in [(ulag.GridSpec, "GridSpec"), (ulag.run_grid, "run_grid")]:
        with pytest.raises(exc) as info:
            call(**kw)
        msg = str(info.value)
        assert (caller + needle if needle.startswith("(") else needle) in msg, msg
        speaks_python(msg)


def test_a_stream_grid_runs_into_the_camera_columns_typed(tmp_path):
    run = ulag.run_grid(**STREAM, out=tmp_path / "stream")
    e = run.episodes
    assert len(run) == 8
    assert isinstance(e["latency"], np.ma.MaskedArray) and e["latency"].dtype.kind == "U"
    assert not np.ma.getmaskarray(e["latency"]).any()
    assert list(e["latency"]) == ["fixed:66"] * 4 + ["uniform:100:250"] * 4
    assert list(e["updates"]) == (["once"] * 2 + ["every-frame"] * 2) * 2
    assert list(e["seed"]) == [0, 1] * 4
    for name, value in [("period_ms", 33.3), ("drop_prob", 0.02), ("hold_prob", 0.1), ("lag_ms", 0.0)]:
        assert e[name].dtype == np.float64 and (e[name] == value).all(), name
    assert e["updates_applied"].dtype == np.int64
    assert isinstance(e["frames_delivered"], np.ma.MaskedArray)
    assert run.info["grid"]["latencies"] == ["fixed:66", "uniform:100:250"]
    # The spec and keyword forms run the same grid.
    again = ulag.run_grid(ulag.GridSpec(**STREAM), ulag.RunOptions(out=tmp_path / "again"))
    assert again.info["grid"] == run.info["grid"]


def test_on_demand_rows_have_no_latency_none_in_a_record_and_na_in_pandas():
    run = ulag.run_grid(modes=["none"], shifts_cm=[0], lags_ms=[0, 100], seeds=1)
    lat = run.episodes["latency"]
    assert isinstance(lat, np.ma.MaskedArray) and np.ma.getmaskarray(lat).all()
    assert list(run.episodes["updates"]) == ["once", "once"]
    assert (run.episodes["period_ms"] == 0).all()
    rec = ulag.run_episode("nearest", 4, 100, 1)["record"]
    assert rec["latency"] is None and rec["updates"] == "once" and rec["period_ms"] == 0.0
    assert rec["frames_delivered"] is None
    pd = pytest.importorskip("pandas")
    df = run.to_pandas()
    assert str(df["latency"].dtype) == "string" and df["latency"].isna().all()


def test_the_configs_stream_keys_give_the_axes_a_spec_leaves_out():
    config = {"stream.period_ms": 50.0, "stream.latency": "normal:80:10"}
    run = ulag.run_grid(modes=["none"], shifts_cm=[0], lags_ms=[0], seeds=1, config=config)
    e = run.episodes
    assert (list(e["latency"]), list(e["period_ms"])) == (["normal:80:10"], [50.0])
    run = ulag.run_grid(modes=["none"], shifts_cm=[0], lags_ms=[0], seeds=1, config=config,
                        latencies=["fixed:30", "fixed:40"])
    assert list(run.episodes["latency"]) == ["fixed:30", "fixed:40"]
    # The paper's lags are refused with a stream the config asks for.
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["none"], shifts_cm=[0], seeds=1, config=config)
    msg = str(info.value)
    assert "run_grid(lags_ms=…): lag 100 ms with period_ms=50" in msg and "lags_ms=[0]" in msg, msg
    speaks_python(msg)
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["none"], shifts_cm=[0], seeds=1, period_ms=5)
    assert "run_grid(period_ms=…) holds 5" in str(info.value), str(info.value)
    speaks_python(str(info.value))


def test_run_episode_takes_its_camera_from_the_config():
    camera = {"stream.period_ms": 33.3, "stream.latency": "fixed:66", "stream.updates": "every-frame"}
    out = ulag.run_episode("nearest", 4.0, 0.0, 1, config=camera)
    r = out["record"]
    assert (r["period_ms"], r["latency"], r["updates"]) == (33.3, "fixed:66", "every-frame")
    assert r["frame_latency_ms_mean"] == 66.0 and r["updates_applied"] >= 1
    ages = out["trace"]["frame_age_ms"]
    seen = ages[~np.isnan(ages)]
    # One frame per 33.3 ms, each 66 to 76 ms old when delivered.
    assert len(seen) > 10 and ((seen >= 66.0) & (seen < 76.0 + 1e-9)).all()
    # On demand (no stream keys) the record has no camera.
    assert ulag.run_episode("nearest", 4.0, 200.0, 1)["record"]["latency"] is None
    with pytest.raises(ulag.UlagError, match="lag"):
        ulag.run_episode("nearest", 4.0, 200.0, 1, config=camera)
