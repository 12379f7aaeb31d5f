"""The ulag Python package: grids and episodes through the library, Python retargeters plugged
in as batch retargeters (one call per tick per mode), their errors, and parity with the
built-in modes."""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import ulag
from ulag.reference import Nearest as PyNearest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMALL = dict(shifts_cm=[0, 4, 8], lags_ms=[0, 200], seeds=4)



class Probe(PyNearest):
    """`nearest` that keeps every batch it was given."""

    def __init__(self):
        self.batches = []

    def retarget(self, batch):
        self.batches.append(batch)
        return super().retarget(batch)


class IcpProbe(Probe):
    needs = ("icp",)


class PfProbe(Probe):
    needs = ("pf",)


def deterministic(episodes, rows):
    """The episodes' columns at `rows`, without the measured one and the mode."""
    return {
        k: v[rows] for k, v in episodes.items() if k not in ("mode", "retarget_compute_ms")
    }


def assert_same_columns(a, b):
    """Equal columns: of the same type and values, NaN and masked entries where the other's
    are."""
    assert a.keys() == b.keys()
    for k in a:
        assert type(a[k]) is type(b[k]) and a[k].dtype == b[k].dtype, k
        if isinstance(a[k], np.ma.MaskedArray):
            assert (np.ma.getmaskarray(a[k]) == np.ma.getmaskarray(b[k])).all(), k
            a_k, b_k = a[k].filled(0), b[k].filled(0)
        else:
            a_k, b_k = a[k], b[k]
        np.testing.assert_array_equal(a_k, b_k, err_msg=k)


def test_python_nearest_reproduces_builtin_nearest_episode_for_episode_on_the_paper_grid():
    run = ulag.run_grid(modes=["nearest", "py-nearest"], retargeters={"py-nearest": PyNearest()})
    e = run.episodes
    builtin = np.flatnonzero(e["mode"] == "nearest")
    custom = np.flatnonzero(e["mode"] == "py-nearest")
    assert len(builtin) == len(custom) == 1500
    assert_same_columns(deterministic(e, builtin), deterministic(e, custom))
    assert run.success_rate("py-nearest") == run.success_rate("nearest")
    assert e["two_stage"][custom].any() and e["guard_rejected"][custom].any()


def test_a_retargeter_is_called_once_per_tick_with_every_environment_updating_in_it():
    probe = Probe()
    run = ulag.run_grid(modes=["probe"], retargeters={"probe": probe}, **SMALL)
    sizes = [len(b) for b in probe.batches]
    updated = (run.episodes["retarget_latency_ms"] >= 0) & ~run.episodes["guard_rejected"]
    assert 0 < sum(sizes) <= updated.sum()
    assert len(sizes) < sum(sizes), "one call per environment: not batched"


def test_the_batch_holds_what_the_issue_names_in_the_shapes_and_units_it_names():
    probe = Probe()
    ulag.run_grid(
        modes=["probe"],
        retargeters={"probe": probe},
        config={"offsets.hover_m": 0.035, "scene.cube_edge_m": 0.05},
        **SMALL,
    )
    for b in probe.batches:
        n = len(b)
        assert b.proxy.shape == (n, 3) and b.proxy.dtype == np.float64
        assert b.sigma_xy.shape == b.sigma_z.shape == b.n_points.shape == (n,)
        assert b.n_points.dtype == np.int64 and (b.n_points >= 30).all()
        assert b.trusted.shape == (n, 3) and b.goals.shape == (n, 3, 3)
        assert b.cube_edge_m == 0.05
        assert b.offsets == (0.035, 0.002, 0.08)
        # The goals in force: pre above grasp, post above grasp, in metres above the table.
        assert (b.goals[:, 0, 2] > b.goals[:, 1, 2]).all()
        assert (b.goals[:, 2, 2] > b.goals[:, 1, 2]).all()
        assert (np.abs(b.proxy[:, 2]) < 0.1).all()
        # The fresh proxy passed the guard: within 0.45 m of the trusted estimate.
        assert (np.linalg.norm(b.proxy[:, :2] - b.trusted[:, :2], axis=1) <= 0.45).all()
        for i in range(n):
            fresh, stale = b.fresh_cloud(i), b.stale_cloud(i)
            assert fresh.ndim == 2 and fresh.shape[1] == 3 and fresh.dtype == np.float32
            assert len(fresh) >= b.n_points[i] and len(stale) > 0
            # The proxy's x, y lie inside the fresh cloud's footprint.
            lo, hi = fresh[:, :2].min(axis=0), fresh[:, :2].max(axis=0)
            assert (lo - 1e-6 <= b.proxy[i, :2]).all() and (b.proxy[i, :2] <= hi + 1e-6).all()
        assert b.icp_transform is None and b.pf_mean is None
        with pytest.raises(ValueError):
            b.proxy[0, 0] = 1.0


def test_needs_adds_the_icp_registration_or_the_pf_belief():
    icp, pf = IcpProbe(), PfProbe()
    run = ulag.run_grid(modes=["icp-probe", "pf-probe"], retargeters={"icp-probe": icp, "pf-probe": pf}, **SMALL)
    assert icp.batches and pf.batches
    for b in icp.batches:
        n = len(b)
        assert b.icp_transform.shape == (n, 4, 4)
        np.testing.assert_allclose(b.icp_transform[:, 3], np.tile([0, 0, 0, 1.0], (n, 1)))
        assert ((b.icp_fitness >= 0) & (b.icp_fitness <= 1)).all()
        assert b.icp_rmse_m.shape == b.icp_iterations.shape == b.icp_converged.shape == (n,)
        assert b.pf_mean is None
    for b in pf.batches:
        n = len(b)
        assert b.pf_mean.shape == (n, 3) and b.pf_cov.shape == (n, 3, 3)
        np.testing.assert_allclose(b.pf_cov, b.pf_cov.transpose(0, 2, 1))
        assert (b.pf_ess > 0).all() and b.pf_reseeded.dtype == bool
        assert b.icp_transform is None
    e = run.episodes
    icp_rows, pf_rows = e["mode"] == "icp-probe", e["mode"] == "pf-probe"
    assert (~np.isnan(e["icp_fitness"][icp_rows])).any()
    assert np.isnan(e["icp_fitness"][pf_rows]).all()
    assert (~np.isnan(e["pf_ess"][pf_rows])).any()


def test_a_python_exception_ends_the_run_naming_the_mode_and_episode_with_its_traceback(tmp_path):
    class Fails(PyNearest):
        calls = 0

        def retarget(self, batch):
            Fails.calls += 1
            if Fails.calls == 3:
                return self.explode()
            return super().retarget(batch)

        def explode(self):
            raise ZeroDivisionError("the retargeter's own message")

    out = tmp_path / "run"
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(
            modes=["none", "fails"], retargeters={"fails": Fails()}, out=out, batch_size=8, **SMALL
        )
    msg = str(info.value)
    for needle in ["mode `fails`", "shift_cm=", "seed=", "Traceback", "in explode",
                   "ZeroDivisionError: the retargeter's own message"]:
        assert needle in msg, f"lacks {needle!r}: {msg}"
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    # The rows of the episodes finished before the error stay.
    rows = (out / "episodes.csv").read_text().splitlines()
    assert rows[0].startswith(
        "mode,shift_cm,lag_ms,latency,period_ms,updates,drop_prob,hold_prob,speed_cm_s,seed"
    )
    assert 1 < len(rows) < 1 + 2 * 24
    assert json.loads((out / "run.json").read_text())["status"] == "running"


@pytest.mark.parametrize(
    "answer, needle",
    [
        (lambda b: np.zeros((len(b), 3)), "shape"),
        (lambda b: np.zeros((len(b) + 1, 3, 3)), "shape"),
        (lambda b: "goals", "not a float array"),
    ],
)
def test_an_answer_of_the_wrong_shape_is_a_clear_error(answer, needle):
    class Wrong:
        def retarget(self, batch):
            return answer(batch)

    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["wrong"], retargeters={"wrong": Wrong()}, **SMALL)
    msg = str(info.value)
    assert needle in msg and "mode `wrong`" in msg, msg
    assert ", 3, 3)" in msg


def test_nan_goals_are_an_error_naming_the_episode():
    class NanGoals(PyNearest):
        def retarget(self, batch):
            g = super().retarget(batch)
            g[:, 1, 2] = np.nan
            return g

    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["nan"], retargeters={"nan": NanGoals()}, **SMALL)
    msg = str(info.value)
    for needle in ["mode `nan`", "seed=", "goals.grasp", "NaN"]:
        assert needle in msg, msg


def test_out_is_a_run_directory_as_the_cli_writes_one(tmp_path):
    run = ulag.run_grid(modes=["nearest", "py"], retargeters={"py": PyNearest()}, out=tmp_path / "r", **SMALL)
    d = tmp_path / "r"
    assert run.dir == str(d)
    for f in ["episodes.csv", "run.json", "summary.csv", "summary.md", "paired.csv",
              "figures/fig2_success_heatmap.png", "figures/success_vs_shift.svg"]:
        assert (d / f).is_file(), f
    assert run.info["status"] == "complete"
    assert [m for m in run.info["grid"]["modes"]] == ["nearest", "py"]
    assert len(run) == 2 * 24 and set(run.summary["scope"]) == {"cell", "mode"}
    # A second run into the same directory is refused, as by `ulag grid --out`.
    with pytest.raises(ulag.UlagError, match="holds another run's results"):
        ulag.run_grid(modes=["nearest"], out=d, **SMALL)


def ulag_binary():
    exe = shutil.which("ulag") or os.path.join(REPO, "target", "release", "ulag")
    if not os.path.exists(exe):
        pytest.skip(f"no ulag binary at {exe} (cargo build --release builds it)")
    return exe


def test_a_builtin_grid_from_python_agrees_with_the_cli(tmp_path):
    exe = ulag_binary()
    ulag.run_grid(modes=["nearest", "uar-pf"], out=tmp_path / "py", config={"servo.max_step_m": 0.0025}, **SMALL)
    subprocess.run(
        [exe, "grid", "--out", str(tmp_path / "cli"), "--modes", "nearest,uar-pf",
         "--shifts-cm", "0,4,8", "--lags-ms", "0,200", "--seeds", "4", "--backend", "cpu",
         "--set", "servo.max_step_m=0.0025", "--quiet"],
        check=True, capture_output=True,
    )
    cmp = subprocess.run([exe, "compare", str(tmp_path / "py"), str(tmp_path / "cli")],
                         capture_output=True, text=True)
    assert cmp.returncode == 0 and "the runs agree" in cmp.stdout + cmp.stderr, cmp.stdout
    py = json.loads((tmp_path / "py" / "run.json").read_text())
    cli = json.loads((tmp_path / "cli" / "run.json").read_text())
    assert py["config_toml"] == cli["config_toml"] and py["grid"] == cli["grid"]


def test_config_keys_are_checked_as_by_set():
    with pytest.raises(ulag.UlagError, match="unknown config key `servo.max_stepp`"):
        ulag.run_grid(modes=["nearest"], config={"servo.max_stepp": 0.003}, **SMALL)
    with pytest.raises(ulag.UlagError, match="servo.max_step_m"):
        ulag.run_grid(modes=["nearest"], config={"servo.max_step_m": -1.0}, **SMALL)


@pytest.mark.parametrize(
    "grid, needle",
    [
        (dict(shifts_cm=[0, 2, 2]), "run_grid(shifts_cm=…): 2 is given twice"),
        (dict(lags_ms=[0, 33.3333]), "run_grid(lags_ms=…): 33.3333 is not a whole number of microseconds"),
        (dict(lags_ms=[-10]), "run_grid(lags_ms=…) holds -10"),
        (dict(shifts_cm=[30]), "run_grid(shifts_cm=…) holds 30"),
        (dict(seeds=4294967295), "lower seeds="),
        (dict(seeds=0), "the grid is empty"),
    ],
)
def test_grid_errors_name_run_grids_keywords_and_no_command_line_flag(tmp_path, grid, needle):
    args = {**SMALL, **grid}
    with pytest.raises(ulag.UlagError) as info:
        ulag.run_grid(modes=["nearest"], out=tmp_path / "run", **args)
    msg = str(info.value)
    assert needle in msg and "--" not in msg, msg
    assert not (tmp_path / "run").exists()


def test_names_modes_and_needs_are_checked():
    with pytest.raises(ValueError, match="built-in mode `nearest`"):
        ulag.run_grid(modes=["nearest"], retargeters={"Nearest": PyNearest()}, **SMALL)
    with pytest.raises(ulag.UlagError, match="mode `stranger` is neither a built-in mode") as info:
        ulag.run_grid(modes=["stranger"], **SMALL)
    assert 'retargeters={"stranger": …}' in str(info.value) and "::" not in str(info.value)

    class BadNeeds(PyNearest):
        needs = ("gps",)

    with pytest.raises(ValueError, match="gps"):
        ulag.run_grid(modes=["b"], retargeters={"b": BadNeeds()}, **SMALL)
    with pytest.raises(TypeError, match="retarget"):
        ulag.run_grid(modes=["o"], retargeters={"o": object()}, **SMALL)


def test_default_modes_are_the_builtin_ones_then_the_retargeters():
    run = ulag.run_grid(retargeters={"py": PyNearest()}, shifts_cm=[4], lags_ms=[100], seeds=2)
    assert list(dict.fromkeys(run.episodes["mode"])) == list(ulag.PAPER_MODES) + ["py"]
    assert ulag.PAPER_MODES == ("none", "nearest", "icp", "uar", "uar-pf")
    assert ulag.BUILTIN_MODES == ulag.PAPER_MODES + ("uar-pf-cv",)


def test_run_episode_gives_the_record_the_trace_and_the_report():
    grid = ulag.run_grid(modes=["py"], retargeters={"py": PyNearest()}, shifts_cm=[6], lags_ms=[200], seeds=3)
    ep = ulag.run_episode("py", 6, 200, 2, retargeter=PyNearest())
    rec = ep["record"]
    assert rec["mode"] == "py" and rec["seed"] == 2 and isinstance(rec["success"], bool)
    row = int(np.flatnonzero(grid.episodes["seed"] == 2)[0])
    for k, v in rec.items():
        if k != "retarget_compute_ms":
            g = grid.episodes[k][row]
            if g is np.ma.masked:
                assert v is None, k
            else:
                assert (g == v) or (isinstance(v, float) and np.isnan(v) and np.isnan(g)), k
    t = ep["trace"]
    assert len(t["t_s"]) == rec["ticks"]
    assert {"phase", "ee_x", "goal_z", "cube_yaw", "contact", "q7"} <= t.keys()
    assert t["ee_z"].dtype == np.float64 and t["phase"].dtype.kind == "U"
    assert ep["retarget"]["mode"] == "py" and ep["retarget"]["goals_after"] is not None
    builtin = ulag.run_episode("nearest", 6, 200, 2)
    assert builtin["record"]["ticks"] == rec["ticks"]
    for name in ["nearest", "NEAREST", "Uar-PF"]:
        with pytest.raises(ValueError, match="built-in"):
            ulag.run_episode(name, 6, 200, 2, retargeter=PyNearest())


def test_to_pandas():
    pd = pytest.importorskip("pandas")
    run = ulag.run_grid(modes=["nearest"], **SMALL)
    df = run.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == 24
    assert list(df.columns) == list(run.episodes)


def test_uar_pf_cv_is_built_in_and_runs():
    ep = ulag.run_episode("uar-pf-cv", 0, 200, 1)
    assert ep["record"]["mode"] == "uar-pf-cv" and ep["record"]["success"]
    run = ulag.run_grid(modes=["uar-pf", "uar-pf-cv"], shifts_cm=[4], lags_ms=[100], seeds=2)
    assert list(dict.fromkeys(run.episodes["mode"])) == ["uar-pf", "uar-pf-cv"]
