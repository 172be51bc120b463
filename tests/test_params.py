"""visrl.core.params: notebook parameters declared once, validated by one helper."""

from dataclasses import dataclass

import pytest

from visrl.core.params import Choice, Int, NotebookParams, Seq, derived, mode, plain


@dataclass(frozen=True)
class Demo(NotebookParams):
    n_runs: int | None = mode(full=50, quick=4, check=Int(min=1))
    """independent runs"""
    path_runs: int | None = derived(lambda p: min(3, p.n_runs), check=Int(min=1, max=lambda p: p.n_runs))
    """runs whose paths are recorded (at most n_runs)"""
    task: str = plain("one_goal", check=Choice(("one_goal", "two_goal")))
    """which task"""
    sizes: list = plain([20, 40], check=Seq(Int(min=2)))
    """world sizes"""


def namespace(**over):
    ns = dict(
        quick=True,
        seed=0,
        figures_dir=None,
        findings_path=None,
        n_runs=None,
        path_runs=None,
        task="one_goal",
        sizes=[20, 40],
    )
    ns.update(over)
    return ns


def test_mode_defaults_and_write_back():
    ns = namespace()
    p = Demo.resolve(ns)
    assert (p.n_runs, p.path_runs, ns["n_runs"], ns["path_runs"]) == (4, 3, 4, 3)
    assert Demo.resolve(namespace(quick=False)).n_runs == 50


def test_derived_default_follows_the_users_value():
    p = Demo.resolve(namespace(n_runs=1))
    assert p.path_runs == 1  # not the 3 derived for another run count


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("n_runs", 0, "n_runs must be an integer in [1, inf]"),
        ("path_runs", 9, "path_runs must be an integer in [1, 4]"),
        ("task", "two_goals", "task must be one of 'one_goal', 'two_goal'"),
        ("sizes", [20, 1], "sizes[1] must be an integer in [2, inf]"),
        ("sizes", 20, "sizes must be a list"),
        ("quick", "yes", "quick must be True, False or None"),
        ("seed", -1, "seed must be an integer in [0, inf]"),
    ],
)
def test_bad_values_name_the_parameter(name, value, needle):
    with pytest.raises(ValueError) as err:
        Demo.resolve(namespace(**{name: value}))
    assert needle in str(err.value)


def test_missing_parameter_is_named():
    ns = namespace()
    del ns["task"]
    with pytest.raises(ValueError, match="does not define task"):
        Demo.resolve(ns)


def test_docs_mirror_the_dataclass():
    docs = Demo.field_docs()
    assert docs["n_runs"] == "independent runs" and "master seed" in docs["seed"]
    assert list(Demo.resolve(namespace()).describe().index)[:2] == ["quick", "seed"]
