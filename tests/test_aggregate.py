import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from scipy import stats as st  # noqa: E402

from visrl.analysis.aggregate import iqm, iqm_table, performance_profiles  # noqa: E402
from visrl.plots.learning import performance_profile_plot  # noqa: E402


def test_iqm_reference_values():
    x = np.arange(1.0, 9.0)  # middle half: 3, 4, 5, 6
    assert iqm(x) == 4.5 == st.trim_mean(x, 0.25)
    y = np.random.default_rng(0).normal(size=40)
    assert iqm(y) == pytest.approx(st.trim_mean(y, 0.25), rel=1e-12)
    # n = 10: quartiles at positions 2.5 and 7.5, the boundary values weigh one half
    z = np.arange(10.0)
    assert iqm(z) == pytest.approx((0.5 * 2 + 3 + 4 + 5 + 6 + 0.5 * 7) / 5)
    assert np.allclose(iqm(np.stack([x, 2 * x])), [4.5, 9.0])


def _final():
    rng = np.random.default_rng(3)
    rows = []
    for cond, shift in [("primitive", 0.0), ("extended", -20.0)]:
        for task in ("one_goal", "two_goal"):
            for run in range(12):
                rows.append(
                    {"condition": cond, "task": task, "run": run, "steps": 100 + shift + 10 * rng.standard_normal()}
                )
    return pd.DataFrame(rows)


def test_iqm_table_intervals_seeded():
    f = _final()
    t = iqm_table(f, by=["condition"], n_resamples=500, seed_seq=np.random.SeedSequence(1))
    assert list(t.columns) == ["condition", "iqm", "lo", "hi", "mean", "n_runs"]
    assert t.n_runs.tolist() == [24, 24]
    assert (t.lo < t.iqm).all() and (t.iqm < t.hi).all()
    p = t.set_index("condition")
    assert p.loc["extended", "hi"] < p.loc["primitive", "lo"]
    again = iqm_table(f, by=["condition"], n_resamples=500, seed_seq=np.random.SeedSequence(1))
    pd.testing.assert_frame_equal(t, again)
    with pytest.raises(ValueError, match="columns"):
        iqm_table(f, value="nope")


def test_performance_profiles_and_plot():
    f = _final()
    prof = performance_profiles(f, by=["condition"], n_resamples=300)
    assert set(prof.columns) == {"condition", "tau", "fraction", "lo", "hi", "n_runs"}
    for _, g in prof.groupby("condition"):
        assert np.all(np.diff(g["fraction"].to_numpy()) >= 0)
        assert (g.lo <= g.fraction + 1e-12).all() and (g.fraction <= g.hi + 1e-12).all()
    ext = prof[prof.condition == "extended"]
    assert ext.fraction.iloc[-1] == 1.0  # every run at or below the largest score
    one = performance_profiles(f, by=["condition"], taus=[90.0])
    for cond, g in f.groupby("condition"):
        assert one.set_index("condition").loc[cond, "fraction"] == pytest.approx((g.steps <= 90.0).mean())
    fig, ax = plt.subplots()
    performance_profile_plot(ax, prof)
    assert len(ax.get_lines()) == 2
    plt.close(fig)
