"""The README's Python example runs as written (with a stand-in for matplotlib where it is not
installed) and its retargeter does what the README says: `nearest` with 1 cm more hover."""

import os
import re
import sys
import types

import numpy as np
import pytest

import ulag

README = os.path.join(os.path.dirname(__file__), "..", "..", "README.md")


def readme_example():
    text = open(README).read()
    section = text[text.index("## Python\n"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def stand_in_pyplot(saved):
    """A pyplot that keeps what was plotted and writes an empty file where told to save."""
    plt = types.ModuleType("matplotlib.pyplot")
    plt.lines = []
    plt.plot = lambda x, y, *a, **k: plt.lines.append((list(x), list(y), k.get("label")))
    plt.xlabel = plt.ylabel = plt.legend = lambda *a, **k: None

    def savefig(path):
        open(path, "wb").close()
        saved.append(path)

    plt.savefig = savefig
    mpl = types.ModuleType("matplotlib")
    mpl.pyplot = plt
    return mpl, plt


def test_the_readme_example_runs_and_plots_its_mode_beside_uar_pf(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    saved = []
    try:
        import matplotlib

        matplotlib.use("Agg")
        real = True
    except ImportError:
        mpl, plt = stand_in_pyplot(saved)
        monkeypatch.setitem(sys.modules, "matplotlib", mpl)
        monkeypatch.setitem(sys.modules, "matplotlib.pyplot", plt)
        real = False
    code = readme_example()
    assert len(code.strip().splitlines()) <= 12
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    run = scope["run"]
    assert (tmp_path / "success.png").is_file()
    assert len(run) == 3000
    if not real:
        labels = [line[2] for line in sys.modules["matplotlib.pyplot"].lines]
        assert labels == ["higher-hover", "uar-pf"]
    # Its goals are `nearest`'s with the pre-grasp 1 cm higher.
    probe = scope["HigherHover"]()
    batch = types.SimpleNamespace(
        offsets=(0.03, 0.002, 0.08),
        proxy=np.array([[0.01, -0.02, 0.02], [0.0, 0.05, 0.018]]),
        cube_edge_m=0.04,
    )
    g = probe.retarget(batch)
    assert g.shape == (2, 3, 3)
    np.testing.assert_allclose(g[:, :, :2], np.repeat(batch.proxy[:, None, :2], 3, axis=1))
    top = batch.proxy[:, 2] + 0.02
    np.testing.assert_allclose(g[:, :, 2], np.stack([top + 0.04, top - 0.002, top + 0.08], 1))
    assert run.success_rate("higher-hover") > 0.8
