"""Ctrl-C during a run: SIGINT stops it within a tick with every finished row on disk and
raises KeyboardInterrupt; `RunOptions(out=…, resume=True)`, in the same process or a new one,
completes it to the rows of a clean run (custom Python modes included); a retargeter's own
KeyboardInterrupt or SystemExit comes out as itself."""

import _thread
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import ulag
from ulag.reference import Nearest

SPEC = ulag.GridSpec(modes=["nearest", "py"], shifts_cm=[0, 4, 8], lags_ms=[0, 200], seeds=8)
TOTAL = 2 * 3 * 2 * 8


@pytest.fixture(autouse=True)
def python_handles_sigint():
    """Python's own SIGINT handler, whatever this process inherited: a process started in the
    background by a non-interactive shell (as CI may start the tests) has SIGINT ignored, and
    Python then installs no handler, so that neither Ctrl-C nor `interrupt_main` reaches it."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


class InterruptsOnCall(Nearest):
    """`nearest`, which on its `at`-th call sends the main thread a SIGINT (as Ctrl-C does)
    and notes when; its later calls each take 20 ms, so that the run cannot end before the
    signal is seen (the main thread looks every 50 ms) however fast the machine is."""

    def __init__(self, at):
        self.at, self.calls, self.sent = at, 0, None

    def retarget(self, batch):
        self.calls += 1
        if self.calls == self.at:
            self.sent = time.monotonic()
            _thread.interrupt_main()
        elif self.sent is not None:
            time.sleep(0.02)
        return super().retarget(batch)


def rows(dir):
    """The deterministic columns of a run's episodes (all but the measured compute time)."""
    e = ulag.run_grid(SPEC, ulag.RunOptions(out=dir, resume=True, retargeters={"py": Nearest()})).episodes
    return {k: (np.ma.getdata(v), np.ma.getmaskarray(v)) for k, v in e.items() if k != "retarget_compute_ms"}


def assert_same_rows(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k][0], b[k][0], err_msg=k)
        np.testing.assert_array_equal(a[k][1], b[k][1], err_msg=k)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "run"
    ulag.run_grid(SPEC, ulag.RunOptions(out=out, retargeters={"py": Nearest()}))
    return rows(out)


def data_rows(dir):
    with open(os.path.join(dir, "episodes.csv")) as f:
        return len(f.read().splitlines()) - 1


def test_ctrl_c_stops_within_a_tick_keeps_the_rows_and_resume_completes_the_run(tmp_path, clean):
    out = tmp_path / "run"
    py = InterruptsOnCall(at=3)
    with pytest.raises(KeyboardInterrupt) as info:
        ulag.run_grid(SPEC, ulag.RunOptions(out=out, batch_size=16, retargeters={"py": py}))
    caught = time.monotonic()
    # Stopped at the end of the tick: well before the grid's other batches ran.
    assert py.sent is not None and caught - py.sent < 2.0
    done = data_rows(out)
    assert 0 < done < TOTAL
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    if sys.version_info >= (3, 11):
        (note,) = info.value.__notes__
        assert f"after {done} of the {TOTAL} episodes" in note and "resume=True" in note
    resumed = ulag.run_grid(SPEC, ulag.RunOptions(out=out, resume=True, retargeters={"py": Nearest()}))
    assert resumed.info["status"] == "complete" and resumed.info["episodes_resumed"] == done
    assert_same_rows(rows(out), clean)


def test_ctrl_c_without_out_keeps_the_temporary_run_to_resume(clean):
    py = InterruptsOnCall(at=2)
    with pytest.raises(KeyboardInterrupt) as info:
        ulag.run_grid(modes=list(SPEC.modes), shifts_cm=SPEC.shifts_cm, lags_ms=SPEC.lags_ms,
                      seeds=SPEC.seeds, batch_size=16, retargeters={"py": py})
    if sys.version_info < (3, 11):
        pytest.skip("the note naming the directory needs Python 3.11")
    (note,) = info.value.__notes__
    kept = os.path.dirname(note.split("their rows are in ")[1].split(", and")[0])
    try:
        assert os.path.basename(kept).startswith("ulag-run-") and 0 < data_rows(kept) < TOTAL
        assert_same_rows(rows(kept), clean)
    finally:
        shutil.rmtree(kept)


def test_a_signal_handler_that_does_not_raise_lets_the_run_go_on(tmp_path):
    seen = []
    previous = signal.signal(signal.SIGINT, lambda *_: seen.append(1))
    try:
        run = ulag.run_grid(SPEC, ulag.RunOptions(out=tmp_path / "run", retargeters={"py": InterruptsOnCall(at=2)}))
    finally:
        signal.signal(signal.SIGINT, previous)
    assert seen == [1] and len(run) == TOTAL and run.info["status"] == "complete"


CHILD = textwrap.dedent(
    """
    import signal, sys, time
    import ulag

    # Python's own SIGINT handler even where this process inherited SIGINT ignored.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from ulag.reference import Nearest

    class Slow(Nearest):
        def retarget(self, batch):
            time.sleep(0.05)
            return super().retarget(batch)

    spec = ulag.GridSpec(modes=["nearest", "py"], shifts_cm=[0, 4, 8], lags_ms=[0, 200], seeds=8)
    resume = sys.argv[2] == "resume"
    py = Nearest() if resume else Slow()
    run = ulag.run_grid(spec, ulag.RunOptions(out=sys.argv[1], batch_size=8, resume=resume, retargeters={"py": py}))
    print(len(run), run.info["episodes_resumed"])
    """
)


def test_sigint_to_a_process_running_a_grid_and_resume_in_a_new_process(tmp_path, clean):
    out = tmp_path / "run"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    child = subprocess.Popen([sys.executable, str(script), str(out), "new"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "episodes.csv").exists() or data_rows(out) < 1:
        assert child.poll() is None and time.monotonic() < deadline, child.communicate()
        time.sleep(0.02)
    child.send_signal(signal.SIGINT)
    sent = time.monotonic()
    _, err = child.communicate(timeout=60)
    assert time.monotonic() - sent < 5.0
    assert child.returncode != 0 and "KeyboardInterrupt" in err, err
    done = data_rows(out)
    assert 0 < done < TOTAL
    again = subprocess.run([sys.executable, str(script), str(out), "resume"],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert again.stdout.split() == [str(TOTAL), str(done)]
    assert_same_rows(rows(out), clean)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit])
def test_keyboard_interrupt_or_system_exit_in_retarget_comes_out_as_itself(tmp_path, exc):
    class Raises(Nearest):
        calls = 0

        def retarget(self, batch):
            Raises.calls += 1
            if Raises.calls == 2:
                raise exc("from retarget")
            return super().retarget(batch)

    out = tmp_path / "run"
    with pytest.raises(exc, match="from retarget"):
        ulag.run_grid(SPEC, ulag.RunOptions(out=out, batch_size=16, retargeters={"py": Raises()}))
    assert 0 < data_rows(out) < TOTAL
    if exc is KeyboardInterrupt and sys.version_info >= (3, 11):
        # Without out=, the temporary run is kept and the note says where.
        Raises.calls = 0
        with pytest.raises(exc) as info:
            ulag.run_grid(SPEC, ulag.RunOptions(batch_size=16, retargeters={"py": Raises()}))
        (note,) = info.value.__notes__
        kept = note.split("is kept in ")[1].split(";")[0]
        try:
            assert 0 < data_rows(kept) < TOTAL
        finally:
            shutil.rmtree(kept)
