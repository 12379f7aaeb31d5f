"""The columns a run is read back into keep their documented types whatever the cells hold
(mode names that look like numbers or booleans), counts and flags stay ints and bools (masked
where a mode has none), and loading costs little more than the arrays themselves."""

import csv
import tracemalloc

import numpy as np
import pytest

import ulag
from ulag import _columns
from ulag.reference import Nearest

SMALL = dict(shifts_cm=[0, 4], lags_ms=[0, 200], seeds=2)
TRICKY = ["1", "nan", "true", "1e3"]

DTYPES = {_columns.STR: "U", _columns.FLOAT: "f", _columns.INT: "i", _columns.BOOL: "b"}


def assert_documented_types(columns, type_of, optional=frozenset()):
    for name, a in columns.items():
        kind = type_of(name)
        assert kind is not None, f"column {name} is in no schema"
        assert a.dtype.kind == DTYPES[kind], (name, a.dtype)
        assert isinstance(a, np.ma.MaskedArray) == (name in optional), name


@pytest.fixture(scope="module")
def tricky_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tricky") / "run"
    retargeters = {m: Nearest() for m in TRICKY}
    return ulag.run_grid(modes=TRICKY + ["icp", "uar-pf"], retargeters=retargeters, out=out, **SMALL)


def test_mode_names_that_look_like_numbers_or_booleans_stay_names(tricky_run):
    e, s = tricky_run.episodes, tricky_run.summary
    assert e["mode"].dtype.kind == "U" and s["mode"].dtype.kind == "U"
    assert list(dict.fromkeys(e["mode"])) == TRICKY + ["icp", "uar-pf"]
    assert tricky_run.success_rate("true") == tricky_run.success_rate("1")


def test_every_column_has_its_documented_type(tricky_run):
    with open(f"{tricky_run.dir}/episodes.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header == list(_columns.EPISODE_COLUMNS), "the library's columns changed"
    assert_documented_types(tricky_run.episodes, _columns.EPISODE_COLUMNS.get, _columns.OPTIONAL)
    assert_documented_types(tricky_run.summary, _columns.summary_type)


def test_counts_and_flags_are_ints_and_bools_masked_where_a_mode_has_none(tricky_run):
    e = tricky_run.episodes
    icp, pf = e["mode"] == "icp", e["mode"] == "uar-pf"
    iters, reseeded = e["icp_iterations"], e["pf_reseeded"]
    assert iters.dtype == np.int64 and reseeded.dtype == np.bool_
    assert (np.ma.getmaskarray(iters) == ~icp).all()
    assert (np.ma.getmaskarray(reseeded) == ~pf).all()
    assert (iters[icp] >= 1).all()
    assert e["ticks"].dtype == np.int64 and e["seed"].dtype == np.int64
    assert e["success"].dtype == np.bool_ and e["guard_rejected"].dtype == np.bool_
    assert tricky_run.summary["n"].dtype == np.int64


def test_a_single_record_has_none_where_its_mode_has_no_value():
    rec = ulag.run_episode("nearest", 4, 100, 1)["record"]
    assert rec["icp_iterations"] is None and rec["pf_reseeded"] is None
    assert isinstance(rec["ticks"], int) and isinstance(rec["success"], bool)
    rec = ulag.run_episode("icp", 4, 100, 1)["record"]
    assert isinstance(rec["icp_iterations"], int) and rec["pf_reseeded"] is None


def test_to_pandas_gives_nullable_ints_and_booleans(tricky_run):
    pd = pytest.importorskip("pandas")
    df = tricky_run.to_pandas()
    assert str(df["icp_iterations"].dtype) == "Int64"
    assert str(df["pf_reseeded"].dtype) == "boolean"
    icp = (df["mode"] == "icp").to_numpy()
    assert df["icp_iterations"][~icp].isna().all() and df["icp_iterations"][icp].notna().all()
    assert df["ticks"].dtype == np.int64 and df["success"].dtype == bool
    assert df["mode"].tolist()[:1] == ["1"]
    assert len(tricky_run.summary_pandas()) == len(tricky_run.summary["scope"])


def test_loading_episodes_costs_little_more_than_the_arrays(tricky_run, tmp_path):
    # 100 copies of the run's rows: ≈ 9,600 rows.
    src = f"{tricky_run.dir}/episodes.csv"
    lines = open(src).read().splitlines(keepends=True)
    big = tmp_path / "episodes.csv"
    big.write_text(lines[0] + "".join(lines[1:]) * 100)
    tracemalloc.start()
    try:
        cols = _columns.read_columns(big, _columns.EPISODE_COLUMNS.get, _columns.OPTIONAL)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    arrays = sum(
        a.nbytes + (np.ma.getmaskarray(a).nbytes if isinstance(a, np.ma.MaskedArray) else 0)
        for a in cols.values()
    )
    assert len(cols["mode"]) == 100 * (len(lines) - 1)
    # A list of rows of str cells costs ≈ 8× the arrays; the columns parsed into typed
    # buffers cost ≈ 1.2×.
    assert peak < 2 * arrays, f"peak {peak} B for {arrays} B of arrays"


def test_a_cell_that_does_not_parse_names_its_row_and_column(tmp_path):
    p = tmp_path / "episodes.csv"
    p.write_text("mode,seed,success\nnearest,1,true\nnearest,x,false\n")
    with pytest.raises(ValueError, match=r"row 3, column seed \(int\): invalid literal"):
        _columns.read_columns(p, {"mode": "str", "seed": "int", "success": "bool"}.get)
    p.write_text("mode,seed,success\nnearest,1,yes\n")
    with pytest.raises(ValueError, match="row 2, column success \\(bool\\): 'yes' is neither true nor false"):
        _columns.read_columns(p, {"mode": "str", "seed": "int", "success": "bool"}.get)
