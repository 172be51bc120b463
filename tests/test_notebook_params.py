"""Each notebook's parameters are declared once (visrl.chapters) and its parameters cell mirrors them.

For every notebook: the ``parameters`` cell assigns exactly the dataclass' fields, in order,
with the dataclass defaults and each field's doc as its comment; the cell after it resolves
the parameters with ``ChapterNN.resolve(globals())``; the defaults resolve in quick and full
mode; a bad value of every parameter raises a ValueError that names it; and the smallest run
counts the checks accept (e.g. ``n_runs = 1``) resolve, with the defaults derived from them
following (notebook 04's ``path_runs``).
"""

from __future__ import annotations

import ast
import dataclasses
import io
import tokenize
from pathlib import Path

import nbformat
import pytest

from visrl.chapters.ch01_gridworld import Chapter01
from visrl.chapters.ch02_rooms import Chapter02, Record
from visrl.chapters.ch03_options import Chapter03, Distinct
from visrl.chapters.ch04_corridor import Chapter04
from visrl.chapters.ch05_rgb_yuv import Chapter05, FrameWidth, NoiseModels, Strengths
from visrl.chapters.ch06_sim_to_real import Chapter06, CheckpointLogs, LogFiles
from visrl.chapters.ch07_deviations import Chapter07
from visrl.core.params import Bool, Choice, Int, OptionalPath, Real, Seq

ROOT = Path(__file__).resolve().parents[1]
CHAPTERS = [Chapter01, Chapter02, Chapter03, Chapter04, Chapter05, Chapter06, Chapter07]
IDS = [c.notebook for c in CHAPTERS]


def notebook_cells(cls):
    nb = nbformat.read(ROOT / "notebooks" / f"{cls.notebook}.ipynb", as_version=4)
    i = next(k for k, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    return nb.cells[i].source, nb.cells[i + 1].source


def defaults(cls) -> dict:
    return {
        f.name: (f.default if f.default is not dataclasses.MISSING else f.default_factory())
        for f in dataclasses.fields(cls)
    }


def namespace(cls, quick=True, **over) -> dict:
    ns = defaults(cls)
    ns["quick"] = quick
    ns.update(over)
    return ns


def comments(source: str) -> dict[int, str]:
    """Line number of an assignment -> its comment: trailing on that line, or alone on the line above."""
    toks = tokenize.generate_tokens(io.StringIO(source).readline)
    return {
        t.start[0] + (1 if t.line.lstrip().startswith("#") else 0): t.string.lstrip("#").strip()
        for t in toks
        if t.type == tokenize.COMMENT
    }


@pytest.mark.parametrize("cls", CHAPTERS, ids=IDS)
def test_parameters_cell_mirrors_the_dataclass(cls):
    source, _ = notebook_cells(cls)
    tree = ast.parse(source)
    names, values, lines = [], [], []
    for node in tree.body:
        assert isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name), (
            f"the parameters cell holds plain assignments only; got {ast.unparse(node)!r}"
        )
        names.append(node.targets[0].id)
        values.append(ast.literal_eval(node.value))
        lines.append(node.lineno)
    assert names == [f.name for f in dataclasses.fields(cls)]
    assert dict(zip(names, values)) == defaults(cls)
    docs, notes = cls.field_docs(), comments(source)
    assert {n: notes.get(line, "") for n, line in zip(names, lines)} == {n: docs.get(n, "") for n in names}


@pytest.mark.parametrize("cls", CHAPTERS, ids=IDS)
def test_the_cell_after_parameters_resolves_them_with_the_dataclass(cls):
    _, source = notebook_cells(cls)
    assert f"P = {cls.__name__}.resolve(globals())" in source
    assert "check_" not in source and "pick(" not in source and "resolve_quick" not in source


@pytest.mark.parametrize("cls", CHAPTERS, ids=IDS)
@pytest.mark.parametrize("quick", [True, False])
def test_defaults_resolve(cls, quick):
    ns = namespace(cls, quick)
    p = cls.resolve(ns)
    assert p.quick is quick
    values = p.as_dict()
    for f in dataclasses.fields(cls):
        if "full" in f.metadata:  # mode and derived defaults are filled in
            assert values[f.name] is not None, f.name
        assert ns[f.name] == values[f.name], "resolved values are written back"


def bad_values(check) -> list:
    """Values every check of that kind rejects."""
    if isinstance(check, Int):
        return ["3", 2.5, True] + ([check.min - 1] if check.min is not None else [])
    if isinstance(check, Real):
        return (
            ["0.5", float("nan")]
            + ([check.lo - 1] if check.lo is not None else [])
            + ([check.hi + 1] if check.hi is not None else [])
        )
    if isinstance(check, Choice):
        return ["no_such_choice"]
    if isinstance(check, Bool):
        return ["yes", 1]
    if isinstance(check, Seq):
        return [5, "abc"] + [[v] * max(check.length or 1, check.min_length) for v in bad_values(check.item)[:1]]
    if isinstance(check, Record):
        good = [c.options[0] for _, c in check.items]
        return ["abc", good[:1]] + [good[:i] + ["no_such_choice"] + good[i + 1 :] for i in range(len(good))]
    if isinstance(check, Distinct):
        good = "one_goal" if isinstance(check.item, Choice) else 0.5
        return [5, [good, good], [bad_values(check.item)[0]]]
    if isinstance(check, FrameWidth):
        return [check.min + 2, check.max + 4, check.min - 4]
    if isinstance(check, Strengths):
        return [(0.0,), (0.5, 1.0), (0.0, 1.0, 0.5), (0.0, 2.0), "0, 1"]
    if isinstance(check, NoiseModels):
        return [("fog",), ("sensor+fog",), (3,), "sensor"]
    if isinstance(check, OptionalPath):
        return [3]
    if isinstance(check, LogFiles):
        return [[], ["no_such_log.tlog"], "no_such_log.tlog"]
    if isinstance(check, CheckpointLogs):
        return [["x.tlog"], {60: "no_such_log.tlog"}, {-1: str(ROOT / "data" / "flights" / "val_ep060.tlog")}]
    raise AssertionError(f"no bad values for check {check!r}")


BAD = [
    (cls, f.name, v)
    for cls in CHAPTERS
    for f in dataclasses.fields(cls)
    if f.metadata.get("check") is not None
    for v in bad_values(f.metadata["check"])
]


@pytest.mark.parametrize("cls, name, value", BAD, ids=[f"{c.notebook[:2]}-{n}-{v!r}" for c, n, v in BAD])
def test_a_bad_value_is_rejected_naming_the_parameter(cls, name, value):
    with pytest.raises(ValueError) as err:
        cls.resolve(namespace(cls, **{name: value}))
    assert str(err.value).startswith(name), str(err.value)


@pytest.mark.parametrize(
    "cls, over, needle",
    [
        (Chapter04, {"n_runs": 4, "path_runs": 5}, "path_runs must be an integer in [1, 4]"),
        (Chapter03, {"tasks": ["two_goal"]}, "tasks must include 'one_goal'"),
        (Chapter03, {"gammas": [0.9]}, "gammas must be a list of at least 2 items"),
        (
            Chapter02,
            {"needed_condition": ["one_goal", "sideways", "extended"]},
            "needed_condition[1] (start) must be one of",
        ),
        (Chapter05, {"det_width": 162}, "det_width must be a multiple of 4"),
        (Chapter06, {"train_logs": []}, "train_logs must name at least one flight log"),
    ],
)
def test_bad_values_say_what_is_allowed(cls, over, needle):
    with pytest.raises(ValueError) as err:
        cls.resolve(namespace(cls, **over))
    assert needle in str(err.value)


RUN_COUNTS = [
    (cls, f.name)
    for cls in CHAPTERS
    for f in dataclasses.fields(cls)
    if isinstance(f.metadata.get("check"), Int) and ("runs" in f.name or "reps" in f.name)
]


@pytest.mark.parametrize("cls, name", RUN_COUNTS, ids=[f"{c.notebook[:2]}-{n}" for c, n in RUN_COUNTS])
@pytest.mark.parametrize("quick", [True, False])
def test_the_smallest_accepted_run_count_resolves(cls, name, quick):
    smallest = dataclasses.fields(cls)[[f.name for f in dataclasses.fields(cls)].index(name)].metadata["check"].min
    p = cls.resolve(namespace(cls, quick, **{name: smallest}))
    assert getattr(p, name) == smallest


@pytest.mark.parametrize("quick", [True, False])
def test_path_runs_follows_n_runs(quick):
    assert Chapter04.resolve(namespace(Chapter04, quick, n_runs=1)).path_runs == 1
    assert Chapter04.resolve(namespace(Chapter04, quick, n_runs=2)).path_runs == 2
    assert Chapter04.resolve(namespace(Chapter04, quick, n_runs=10)).path_runs == 3
    assert Chapter04.resolve(namespace(Chapter04, quick, n_runs=10, path_runs=7)).path_runs == 7


def test_notebooks_cite_the_thesis_or_the_method_document():
    word = "SP" + "EC"
    for cls in CHAPTERS:
        text = (ROOT / "notebooks" / f"{cls.notebook}.ipynb").read_text(encoding="utf-8")
        assert word not in text, cls.notebook


def test_one_name_per_meaning_across_notebooks():
    # every notebook counts its seeded runs per condition as n_runs (so `-p n_runs 5` reaches all of them);
    # counts of another meaning have names of their own, documented in their field's docstring
    for cls in CHAPTERS:
        names = [f.name for f in dataclasses.fields(cls)]
        assert "n_runs" in names and "seed" in names, cls.notebook
        assert not {"n_sim_runs", "n_emu_runs", "room_runs", "n_transfer_runs", "grid_episodes", "room_width"} & set(
            names
        )
        assert all(cls.field_docs().get(n) for n in names if n.endswith("_runs")), cls.notebook
