"""The re-judged verdicts of issue 19, pinned at the full-mode seed.

data/ledger/pinned.json holds, for each claim whose notebook kept its test's inputs
(``Findings.keep_inputs``), the full run's per-run values, the verdict and p-values it got and its
provenance (written by the full batch: ``visrl.analysis.report.write_pinned``). Each test here
re-applies the chapter's judging rule to those values, checks the raw p-value against the
stored one and decides with the stored Holm-corrected p (the notebook's family): the verdict
must be the one the file records AND the corrected one below. A change of the rule, of its
declared margin or of the full run's numbers that flips a verdict fails here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from visrl.analysis.claims import Findings
from visrl.analysis.report import PINNED_JSON
from visrl.chapters import ch02_rooms as ch02
from visrl.chapters import ch03_options as ch03
from visrl.chapters import ch04_corridor as ch04
from visrl.chapters import ch05_rgb_yuv as ch05
from visrl.chapters import ch06_sim_to_real as ch06

#: the corrected verdict of each case issue 19 lists (before: the verdicts of 636bffd)
PINNED = {
    "extended_better_final": "not reproduced",  # before: not shown ("214,069 runs would decide")
    "agent_beats_rule_corridor": "reproduced",  # before: not shown (a log-mean test decided by one stuck run)
    "delay_causes_offset": "not shown",  # before: reproduced at the unsourced 0.5 s latency (now 0 s, issue 20)
    "wait_fix_proposed": "not tested",  # before: reproduced (true by construction)
    # before: not tested (a simulated spread of exactly 0); the room drifts and the tether adds to the real drift (issue 20)
    "real_greater_variance": "reproduced",
    "yuv_because_rgb_noisy": "not tested",  # before: not reproduced (on a noise model whose sign flips)
    "gamma_alpha_not_significant": "not tested",  # before: not reproduced (a +-1,467-step TOST margin)
    # before: one claim "option_cuts_learning_steps", reproduced in 02, "not shown" in 03; now judged in 02
    # only, as the thesis' two sentences (one factor each)
    "option_factor_one_goal": "not reproduced",  # before: reproduced on exact moves (the room drifts since issue 20)
    "option_factor_two_goal": "reproduced",
}


def _arrays(d: dict) -> dict:
    return {k: np.asarray(v, float) for k, v in d.items()}


def _pairs(d: dict) -> dict:
    return {k: tuple(np.asarray(x, float) for x in v) for k, v in d.items()}


#: claim id -> the chapter's rule, rebuilt from the kept inputs and the run's seed
RULES = {
    "extended_better_final": lambda i, seed: ch02.extended_better_test(_pairs(i["final"]), seed),
    "option_factor_one_goal": lambda i, seed: ch02.option_factor_test(_pairs(i["cost"]), seed),
    "option_factor_two_goal": lambda i, seed: ch02.option_factor_test(_pairs(i["cost"]), seed),
    "agent_beats_rule_corridor": lambda i, seed: ch04.beats_rule_test(
        np.asarray(i["agent_steps"], float), i["rule_steps"], True, seed
    ),
    "delay_causes_offset": lambda i, seed: ch06.OffsetClaim(
        np.asarray(i["offset"], float), margin=None, label="final-block steps, emulated flight - no delay"
    ),
    "wait_fix_proposed": lambda i, seed: ch06.wait_fix_test(i["fixed"], i["no_delay"]),
    "real_greater_variance": lambda i, seed: ch06.variance_test(i["emulated"], i["simulated"], seed),
    "yuv_because_rgb_noisy": lambda i, seed: ch05.yuv_reason_test(
        i["yuv_f1"], i["rgb_f1"], ch05.CLAIM_COMPONENT, i.get("strength", 0.5)
    ),
    "gamma_alpha_not_significant": lambda i, seed: ch03.gamma_alpha_test(_arrays(i["groups"]), i["reference"]),
}


def _pinned() -> dict:
    if not PINNED_JSON.exists():
        pytest.fail(f"{PINNED_JSON} is missing: the full batch writes it (python -m visrl.batch)")
    return json.loads(PINNED_JSON.read_text())


def _holm_number(p) -> float:
    """A stored Holm p as a number: "< k/N" or "< 1e-300" is below alpha (0 stands for it)."""
    return 0.0 if isinstance(p, str) else float(p)


@pytest.mark.parametrize("claim_id", sorted(PINNED))
def test_rejudged_verdict_at_the_full_mode_seed(claim_id):
    entry = _pinned().get(claim_id)
    assert entry is not None, f"{claim_id} has no kept inputs in {PINNED_JSON.name}"
    assert entry["source"]["seed"] is not None
    outcome = RULES[claim_id](entry["inputs"], entry["source"]["seed"]).evaluate(Findings("x").alpha)
    if outcome.p_value is None:
        assert entry["p_value"] is None
        verdict = outcome.decide(None)
    else:
        if not isinstance(entry["p_value"], str):  # a p at the test's resolution is stored as text
            assert outcome.p_value == pytest.approx(entry["p_value"], rel=1e-6, abs=1e-300)
        verdict = outcome.decide(_holm_number(entry["p_holm"]))
    assert verdict == entry["verdict"], f"{claim_id}: the rule now gives {verdict!r}, the full run {entry['verdict']!r}"
    assert verdict == PINNED[claim_id], f"{claim_id}: {verdict!r}; evidence: {outcome.evidence}"


def test_every_kept_input_has_a_rule():
    assert set(_pinned()) <= set(RULES), "a notebook keeps inputs for a claim this file does not re-judge"
