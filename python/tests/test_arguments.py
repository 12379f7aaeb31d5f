"""`ulag.GridSpec` and `ulag.RunOptions`, checked on construction; arguments of the wrong type
or out of range refused naming the argument instead of coerced; errors in the words of the
Python API (its arguments), never a command-line flag or a Rust item."""

import dataclasses
import json

import numpy as np
import pytest

import ulag
from ulag.reference import Nearest

SMALL = dict(shifts_cm=[0, 4], lags_ms=[0, 200], seeds=2)


def speaks_python(msg):
    for foreign in ["--", "::", "GridOptions", "Model", "GridSpec {"]:
        assert foreign not in msg, f"{foreign!r} in: {msg}"


@pytest.mark.parametrize(
    "kw, exc, needle",
    [
        (dict(seeds=2.7), TypeError, "seeds must be a whole number"),
        (dict(seeds=True), TypeError, "seeds must be a whole number, not the bool"),
        (dict(seeds=np.float64(3)), TypeError, "seeds"),
        (dict(seeds=2**40), ValueError, "seeds=1099511627776 is out of range"),
        (dict(seeds=-1), ValueError, "seeds=-1"),
        (dict(seed_base=2**32), ValueError, "seed_base=4294967296 is out of range"),
        (dict(seed_base=1.0), TypeError, "seed_base"),
        (dict(shifts_cm=["4"]), TypeError, "shifts_cm[0] must be a real number, not str"),
        (dict(shifts_cm="0,2"), TypeError, "shifts_cm must be a list of numbers"),
        (dict(shifts_cm=[0, 2j]), TypeError, "shifts_cm[1] must be a real number, not complex"),
        (dict(lags_ms=[False]), TypeError, "lags_ms[0]"),
        (dict(lags_ms=[10**400]), ValueError, "lags_ms[0]="),
        (dict(modes=[1]), TypeError, "modes[0] must be a mode name"),
        (dict(modes=["bad name"]), ValueError, "`bad name` is not a valid custom mode name"),
    ],
)
def test_grid_arguments_are_refused_naming_the_argument(kw, exc, needle):
    with pytest.raises(exc) as info:
        ulag.GridSpec(**kw)
    assert needle in str(info.value)
    with pytest.raises(exc) as info:
        ulag.run_grid(**{**SMALL, "modes": ["none"], **kw})
    assert needle in str(info.value)
    speaks_python(str(info.value))


@pytest.mark.parametrize(
    "kw, exc, needle",
    [
        (dict(batch_size=2**70), ValueError, "batch_size=1180591620717411303424 is out of range"),
        (dict(batch_size=0), ValueError, "batch_size=0"),
        (dict(batch_size=8.0), TypeError, "batch_size"),
        (dict(threads=-1), ValueError, "threads=-1"),
        (dict(threads=2.5), TypeError, "threads"),
        (dict(resume=1), TypeError, "resume must be True or False"),
        (dict(resume=True), ValueError, "resume=True needs out="),
        (dict(backend="tpu"), ValueError, 'backend="tpu": expected "cpu", "gpu" or "auto"'),
        (dict(out=3), TypeError, "out must be a path"),
        (dict(config={"servo.max_stepp": 0.003}), ulag.UlagError, "unknown config key `servo.max_stepp`"),
        (dict(config={"servo.max_step_m": -1.0}), ulag.UlagError, "servo.max_step_m"),
        (dict(config={3: 1}), TypeError, "config key 3"),
        (dict(retargeters={"nearest": Nearest()}), ValueError, "built-in mode `nearest`"),
        (dict(retargeters={"x": object()}), TypeError, "retarget"),
        (dict(retargeters=[Nearest()]), TypeError, "retargeters must be a dict"),
    ],
)
def test_run_options_are_checked_on_construction(kw, exc, needle):
    with pytest.raises(exc) as info:
        ulag.RunOptions(**kw)
    assert needle in str(info.value)
    speaks_python(str(info.value))


def test_run_episode_refuses_what_it_would_coerce():
    with pytest.raises(TypeError, match="seed must be a whole number"):
        ulag.run_episode("nearest", 4, 100, 2.7)
    with pytest.raises(ValueError, match="seed=4294967296 is out of range"):
        ulag.run_episode("nearest", 4, 100, 2**32)
    with pytest.raises(ValueError, match="shift_cm=.* is too large for a float"):
        ulag.run_episode("nearest", 10**400, 100, 1)
    with pytest.raises(TypeError, match="lag_ms must be a real number, not str"):
        ulag.run_episode("nearest", 4, "100", 1)


@pytest.mark.parametrize(
    "answer, dtype",
    [(lambda g: g + 0j, "complex128"), (lambda g: g.astype(str), "<U"), (lambda g: g > 0, "bool")],
)
def test_goals_that_are_not_real_numbers_are_refused(answer, dtype):
    class Odd(Nearest):
        def retarget(self, batch):
            return answer(super().retarget(batch))

    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["odd"], retargeters={"odd": Odd()}, **SMALL)
    msg = str(info.value)
    assert f"of dtype {dtype}" in msg and "not a float array of shape" in msg, msg
    assert isinstance(info.value.__cause__, TypeError)


def test_gridspec_is_the_paper_grid_by_default_and_a_frozen_value():
    spec = ulag.GridSpec()
    assert repr(spec).startswith("GridSpec(")
    assert spec.modes is None and spec.seeds == 50 and spec.seed_base == 0
    assert spec.shifts_cm == (0.0, 2.0, 4.0, 6.0, 8.0, 10.0)
    assert spec.lags_ms == (0.0, 100.0, 200.0, 300.0, 400.0)
    assert eval(repr(spec), {"GridSpec": ulag.GridSpec}) == spec
    assert ulag.GridSpec(["nearest"], [0, 2], np.array([0, 100]), np.int64(3), 7) == ulag.GridSpec(
        modes=("nearest",), shifts_cm=(0.0, 2.0), lags_ms=(0.0, 100.0), seeds=3, seed_base=7
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seeds = 3


def test_run_options_take_keywords_only_and_have_the_library_defaults():
    opts = ulag.RunOptions()
    assert repr(opts).startswith("RunOptions(")
    assert (opts.out, opts.threads, opts.backend, opts.resume) == (None, None, "cpu", False)
    assert opts.batch_size == 1024 and opts.config == {} and opts.retargeters == {}
    with pytest.raises(TypeError):
        ulag.RunOptions("runs/mine")
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.resume = True


def test_the_two_forms_of_run_grid_run_the_same_grid(tmp_path):
    spec = ulag.GridSpec(modes=["nearest", "py"], **SMALL)
    a = ulag.run_grid(spec, ulag.RunOptions(out=tmp_path / "a", retargeters={"py": Nearest()}))
    b = ulag.run_grid(modes=["nearest", "py"], out=tmp_path / "b", retargeters={"py": Nearest()}, **SMALL)
    assert a.info["grid"] == b.info["grid"] and a.info["config_toml"] == b.info["config_toml"]
    for k in a.episodes:
        if k != "retarget_compute_ms":
            np.testing.assert_array_equal(np.ma.filled(a.episodes[k], 0), np.ma.filled(b.episodes[k], 0))
    # modes=None: the paper's modes, then every retargeter's.
    run = ulag.run_grid(ulag.GridSpec(shifts_cm=[4], lags_ms=[100], seeds=1),
                        ulag.RunOptions(retargeters={"py": Nearest()}))
    assert list(run.episodes["mode"]) == list(ulag.PAPER_MODES) + ["py"]


def test_the_forms_are_not_mixed():
    with pytest.raises(TypeError, match="give seeds= in the GridSpec"):
        ulag.run_grid(ulag.GridSpec(), seeds=3)
    with pytest.raises(TypeError, match="give out= in the RunOptions"):
        ulag.run_grid(None, ulag.RunOptions(), out="x")
    with pytest.raises(TypeError, match=r"expected a ulag.GridSpec, not list"):
        ulag.run_grid(["nearest"])
    with pytest.raises(TypeError, match="unexpected keyword argument 'seed'"):
        ulag.run_grid(seed=3)


def test_errors_name_the_python_arguments(tmp_path):
    out = tmp_path / "run"
    spec = ulag.GridSpec(modes=["nearest"], **SMALL)
    ulag.run_grid(spec, ulag.RunOptions(out=out))
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(spec, ulag.RunOptions(out=out))
    assert "holds another run's results" in str(info.value) and "resume=True" in str(info.value)
    speaks_python(str(info.value))
    other = ulag.GridSpec(modes=["nearest"], shifts_cm=[0, 4], lags_ms=[0, 200], seeds=3)
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(other, ulag.RunOptions(out=out, resume=True))
    assert "run_grid(out=…, resume=True)" in str(info.value) and "seeds" in str(info.value)
    speaks_python(str(info.value))
    for call, exc, needle in [
        (lambda: ulag.run_grid(modes=["stranger"], **SMALL), ulag.UlagError, "retargeters="),
        (lambda: ulag.run_grid(modes=["nearest"], threads=10**6, **SMALL), ValueError, "threads=1000000"),
        (lambda: ulag.GridSpec(seeds=0), ulag.UlagError, "GridSpec: the grid is empty"),
        (lambda: ulag.GridSpec(shifts_cm=[0, 2, 2]), ulag.UlagError, "GridSpec(shifts_cm=…): 2 is given twice"),
        (lambda: ulag.GridSpec(seeds=2**32 - 1), ulag.UlagError, "GridSpec(seeds=4294967295)"),
        (lambda: ulag.GridSpec(shifts_cm=[1, 1.0000000001]), ulag.UlagError,
         "GridSpec(shifts_cm=…): 1 and 1.0000000001 are one shift"),
        (lambda: ulag.GridSpec(lags_ms=[0, 1e-310]), ulag.UlagError, "GridSpec(lags_ms=…): 1e-310 is not a whole"),
        (lambda: ulag.run_grid(modes=["nearest"], shifts_cm=[30], lags_ms=[0], seeds=1),
         ulag.UlagError, "run_grid(shifts_cm=…) holds 30"),
    ]:
        with pytest.raises(exc) as info:
            call()
        assert needle in str(info.value), str(info.value)
        speaks_python(str(info.value))
    assert json.loads((out / "run.json").read_text())["status"] == "complete"


def test_a_run_of_another_ulag_version_is_not_resumed(tmp_path):
    out = tmp_path / "run"
    spec = ulag.GridSpec(modes=["nearest"], **SMALL)
    ulag.run_grid(spec, ulag.RunOptions(out=out))
    info = json.loads((out / "run.json").read_text())
    info["crate_version"], info["status"] = "0.0.9", "running"
    (out / "run.json").write_text(json.dumps(info))
    csv = out / "episodes.csv"
    csv.write_text("".join(csv.read_text().splitlines(keepends=True)[:3]))
    with pytest.raises(ulag.UlagError) as e:
        ulag.run_grid(spec, ulag.RunOptions(out=out, resume=True))
    assert "written by ulag 0.0.9" in str(e.value) and "another out=" in str(e.value), str(e.value)
    speaks_python(str(e.value))


def test_a_users_own_summary_is_not_overwritten(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.md").write_text("my notes\n")
    with pytest.raises(ulag.UlagError) as e:
        ulag.run_grid(ulag.GridSpec(modes=["nearest"], **SMALL), ulag.RunOptions(out=out))
    assert "summary.md: not a file ulag wrote" in str(e.value) and "another out=" in str(e.value)
    speaks_python(str(e.value))
    assert (out / "summary.md").read_text() == "my notes\n"
    assert not (out / "episodes.csv").exists()
