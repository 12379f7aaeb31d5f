"""What a Python retargeter sees of time and identity: ``batch.episode_keys`` (one
``ulag.EpisodeKey`` per row, the key of per-episode state), ``batch.update_index``,
``batch.now_s`` and the observations' capture and arrival times."""

import numpy as np

import ulag
from ulag import reference

SMALL = dict(shifts_cm=[0, 4, 8], lags_ms=[0, 200], seeds=4)


class MeanOfFresh(reference.MeanOfFresh):
    """The reference's running mean, keeping every batch it was given."""

    def __init__(self):
        super().__init__()
        self.batches = []

    def retarget(self, batch):
        self.batches.append(batch)
        return super().retarget(batch)


def test_each_row_names_its_episode_and_on_demand_there_is_one_update_of_a_fresh_capture():
    probe = MeanOfFresh()
    spec = ulag.GridSpec(modes=["nearest", "mean"], seed_base=7, **SMALL)
    run = ulag.run_grid(spec, ulag.RunOptions(retargeters={"mean": probe}))
    e = run.episodes
    keys = [k for b in probe.batches for k in b.episode_keys]
    assert len(keys) == len(set(keys)) == len(probe.seen) > 0, "an episode was asked twice"
    mean = e["mode"] == "mean"
    episodes = set(zip(e["shift_cm"][mean], e["lag_ms"][mean], e["seed"][mean]))
    for k in keys:
        assert type(k) is ulag.EpisodeKey and hash(k) == hash(tuple(k))
        assert (k.mode, k.seed_base) == ("mean", 7)
        assert (k.shift_cm, k.lag_ms, k.seed) in episodes
        assert type(k.shift_cm) is type(k.lag_ms) is float and type(k.seed) is int
        # On demand: the camera axes of the paper.
        assert (k.period_ms, k.latency, k.updates, k.drop_prob, k.hold_prob) == (0.0, "", "once", 0.0, 0.0)
        assert k.speed_cm_s == 0.0, "a still cube"
    for b in probe.batches:
        n = len(b)
        assert len(b.episode_keys) == n
        assert b.update_index.dtype == np.int64 and (b.update_index == 0).all()
        for a in (b.now_s, b.fresh_capture_s, b.fresh_arrival_s, b.stale_capture_s, b.stale_arrival_s):
            assert a.shape == (n,) and a.dtype == np.float64
        # The fresh capture is taken at the update (age 0); the stale one before the trigger.
        np.testing.assert_array_equal(b.fresh_capture_s, b.now_s)
        np.testing.assert_array_equal(b.fresh_arrival_s, b.now_s)
        np.testing.assert_array_equal(b.stale_arrival_s, b.stale_capture_s)
        assert (b.stale_capture_s < b.now_s).all()
        # The lag is a hold: the update comes at least the lag after the episode's start.
        lags = np.array([k.lag_ms for k in b.episode_keys])
        assert (b.now_s >= lags / 1000 - 1e-9).all()
    # With one update per episode, the running mean is the fresh proxy: `nearest`'s goals.
    nearest = e["mode"] == "nearest"
    for col in ("success", "outcome", "final_error_m", "ee_travel_m", "two_stage"):
        np.testing.assert_array_equal(e[col][mean], e[col][nearest], err_msg=col)


def test_the_key_of_a_row_is_the_same_whichever_batch_it_comes_in():
    a, b = MeanOfFresh(), MeanOfFresh()
    ulag.run_grid(modes=["mean"], retargeters={"mean": a}, batch_size=5, **SMALL)
    ulag.run_grid(modes=["mean"], retargeters={"mean": b}, batch_size=1000, **SMALL)
    assert len([1 for x in a.batches for _ in x.episode_keys]) == len(a.seen)
    assert a.seen.keys() == b.seen.keys()
    for k in a.seen:
        np.testing.assert_array_equal(a.seen[k][1], b.seen[k][1], err_msg=str(k))


def test_a_key_is_a_plain_named_tuple():
    k = ulag.EpisodeKey("nearest", 4.0, 200.0, 3, 0.0, "", "once", 0.0, 0.0, 0.0, 0)
    assert k._fields == (
        "mode", "shift_cm", "lag_ms", "seed", "period_ms", "latency", "updates",
        "drop_prob", "hold_prob", "speed_cm_s", "seed_base",
    )
    assert k == ("nearest", 4.0, 200.0, 3, 0.0, "", "once", 0.0, 0.0, 0.0, 0)
    assert {k: 1}[ulag.EpisodeKey(*k)] == 1
