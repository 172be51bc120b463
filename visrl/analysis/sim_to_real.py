"""Notebook 06's paired tables over :func:`visrl.flight.flights.variant_study`'s frame (one row per variant, run and
episode; variants flown with the same seeds are paired by run): each emulated-flight variant's offset from the
simulation and which part of the emulator causes how much of it."""

from __future__ import annotations

import numpy as np
import pandas as pd

from visrl.analysis.blocks import final_block
from visrl.core.stats import mean_ci

EFFECTS = (
    ("motion noise", "no delay", "simulation"),
    ("delayed perception", "emulated flight", "no delay"),
    ("wait-for-a-fresh-frame fix", "delay + wait fix", "emulated flight"),
    ("delay without motion noise", "delay only", "simulation"),
    ("heading error alone", "heading error only", "simulation"),
    ("position error alone", "position error only", "simulation"),
    ("yaw drift alone", "yaw drift only", "simulation"),
    ("camera noise", "noisy camera", "clean camera"),
    ("all parts (sim-to-real offset)", "emulated flight", "simulation"),
)
"""(effect, variant, minus variant): paired differences that split the sim-to-real offset."""


def _per_run(study: pd.DataFrame, block: int) -> pd.DataFrame:
    keys = ["variant", "run"]
    per_run = study.groupby(keys, sort=False).agg(total=("steps", "sum"), flight_s=("flight_s", "sum"))
    fin = final_block(study, block=block).groupby(keys, sort=False)["steps"].mean().rename("final")
    return per_run.join(fin, how="inner").reset_index()


def offset_table(study: pd.DataFrame, block: int = 10) -> pd.DataFrame:
    """Per variant: total and final steps (95% CIs), their offset from the simulation paired by run, flight hours per
    run."""
    per_run = _per_run(study, block)
    ref = per_run[per_run.variant == "simulation"].set_index("run")
    rows = []
    for v, g in per_run.groupby("variant", sort=False):
        g = g.set_index("run")
        row = {"variant": v, "n_runs": len(g)}
        for col in ("total", "final"):
            m, lo, hi = mean_ci(g[col])
            d, dlo, dhi = mean_ci(g[col] - ref.loc[g.index, col])
            row.update({f"{col}_mean": m, f"{col}_lo": lo, f"{col}_hi": hi})
            row.update({f"{col}_offset": d, f"{col}_offset_lo": dlo, f"{col}_offset_hi": dhi})
        row["flight_h_per_run"] = g["flight_s"].mean() / 3600.0
        rows.append(row)
    return pd.DataFrame(rows)


def effect_table(study: pd.DataFrame, block: int = 10) -> pd.DataFrame:
    """Paired differences of :data:`EFFECTS` (95% CIs); ``share_of_offset`` only where the whole offset's CI excludes 0."""
    per_run = _per_run(study, block).set_index(["variant", "run"])
    have = set(per_run.index.get_level_values(0))
    rows = []
    for name, a, b in EFFECTS:
        if a not in have or b not in have:
            continue
        da, db = per_run.loc[a], per_run.loc[b]
        runs = da.index.intersection(db.index)
        row = {"effect": name, "variant": a, "minus": b, "n_runs": len(runs)}
        for col in ("total", "final", "flight_s"):
            m, lo, hi = mean_ci(da.loc[runs, col] - db.loc[runs, col])
            scale = 3600.0 if col == "flight_s" else 1.0
            key = "flight_h" if col == "flight_s" else col
            row.update({f"{key}_diff": m / scale, f"{key}_lo": lo / scale, f"{key}_hi": hi / scale})
        rows.append(row)
    out = pd.DataFrame(rows)
    if len(out) and (out.effect == EFFECTS[-1][0]).any():
        off = out.set_index("effect").loc[EFFECTS[-1][0]]
        for col in ("total", "final"):
            significant = np.isfinite(off[f"{col}_lo"]) and (off[f"{col}_lo"] > 0 or off[f"{col}_hi"] < 0)
            out[f"{col}_share_of_offset"] = out[f"{col}_diff"] / off[f"{col}_diff"] if significant else np.nan
    return out
