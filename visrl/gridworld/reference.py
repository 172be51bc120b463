"""A per-step pure-Python gridworld learner: the engine's cross-check and the benchmark baseline.

It re-implements the rules of docs/method.md §2 (vision cells looked up in a dict, state strings as keys
of a dict Q-table) instead of using :class:`visrl.gridworld.world.GridWorld`'s tables, so agreeing with
the engine checks both; it draws the engine's numbers in the same order, so it reproduces every episode.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from visrl.core.seeding import CounterStream, make_rng
from visrl.gridworld.engine import Condition, Options
from visrl.gridworld.world import (
    HEADINGS,
    N_ACTIONS,
    OBJECT_SIGNATURES,
    PRIORITY,
    REGION_SIDE,
    SIG_BASE,
    SIG_EMPTY,
    SIG_GOAL1,
    SIG_GOAL2,
    SIG_WALL,
    VISION_LAYOUTS,
    GridWorldParams,
    centre_cell,
)

_DELTAS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # N E S W as (d_row, d_col)


@dataclass
class ReferenceResult:
    """Per-episode metrics (lists, one entry per episode) and the dict Q-table of one run."""

    steps: list[int]
    returns: list[float]
    sum_abs_dq: list[float]
    n_states: list[int]
    success: list[bool]
    Q: dict[str, list[float]]


def run_reference(
    params: GridWorldParams,
    n_episodes: int,
    *,
    alpha: float,
    gamma: float,
    epsilon: float,
    agent_ss: np.random.SeedSequence,
    env_ss: np.random.SeedSequence,
    method: str = "q",
) -> ReferenceResult:
    """Train one run for ``n_episodes``, greedy ties to the lowest action index (``ties="lowest"``)."""
    Condition("reference", params, alpha, gamma, epsilon, n_episodes), Options(method=method)  # validation
    p = params
    if p.start_cell is not None or p.hit_flag or not isinstance(p.layout, str):
        raise ValueError(
            "params must keep the thesis' rules here (start_cell=None, hit_flag=False, a layout named in "
            f"VISION_LAYOUTS); got start_cell={p.start_cell!r}, hit_flag={p.hit_flag!r}, layout={p.layout!r}"
        )
    size, n_act = p.size, N_ACTIONS[p.actions]
    goals = [tuple(g) for g in (p.goals if p.task == "two_goal" else p.goals[:1])]
    n_goals = len(goals)
    vision_reward = (p.reward if p.reward is not None else p.state) == "vision"
    masked, before = p.wall == "masked", p.reward_view == "before"
    layout = VISION_LAYOUTS[p.layout]
    offsets = list(zip(layout.offsets, layout.rewards))
    absolute = p.state == "absolute"
    outside = SIG_WALL if p.wall_detection else SIG_EMPTY
    start = centre_cell(size)
    sig = {start: SIG_BASE} if p.show_base else {}
    sig.update({tuple(o): s for o, s in zip(p.objects, OBJECT_SIGNATURES)})
    sig.update({tuple(p.goals[1]): SIG_GOAL2, tuple(p.goals[0]): SIG_GOAL1})  # goal 1 wins a shared cell
    if p.start == "fixed":
        starts = [(start[0], start[1], 0)]
    else:
        cells = itertools.product(range(1, size + 1), range(1, size + 1), range(4))
        starts = [(r, c, h) for r, c, h in cells if (r, c) not in {tuple(g) for g in p.goals}]
    rng_env = make_rng(env_ss)
    uni = CounterStream(agent_ss)

    side = REGION_SIDE if p.vision_cell == "region" else 1

    def view(r, c, h):  # the side x side grid cells (row, col) of every vision cell, cell 1's centred ahead
        (fr, fc), (rr, rc) = _DELTAS[h], _DELTAS[(h + 1) % 4]
        cells = []
        for (ah, rt), _ in offsets:
            grid_offsets = [(ah * side - i, rt * side + j - side // 2) for i in range(side) for j in range(side)]
            cells.append([(r + a * fr + b * rr, c + a * fc + b * rc) for a, b in grid_offsets])
        return cells

    def seen(region):
        inside = [sig.get(cell, SIG_EMPTY) for cell in region if 1 <= cell[0] <= size and 1 <= cell[1] <= size]
        return max(inside, key=PRIORITY.index) if inside else outside

    def key(r, c, h, visited):
        vis = "".join("1" if v else "0" for v in visited)
        if absolute:
            return f"{HEADINGS[h]}{r:02d}{c:02d}-{vis}"
        return f"{HEADINGS[h]}{''.join(str(seen(region)) for region in view(r, c, h))}-{vis}"

    Q: dict[str, list[float]] = {}  # a state's row is created when the state is first seen

    def select(s, offered):
        u1, u2 = uni.random(), uni.random()
        row = Q.setdefault(s, [0.0] * n_act)
        if u1 < epsilon:
            return max(offered, key=row.__getitem__)  # first maximum: lowest index among ties
        return offered[min(int(u2 * len(offered)), len(offered) - 1)]

    def target(r, c, h, a):  # the cell a translation leads to; None where it would leave the grid
        (fr, fc), (rr, rc) = _DELTAS[h], _DELTAS[(h + 1) % 4]
        ah, rt = {0: (1, 0), 3: (-1, 0), 4: (0, -1), 5: (0, 1)}[a]
        nr, nc = r + ah * fr + rt * rr, c + ah * fc + rt * rc
        return (nr, nc) if 1 <= nr <= size and 1 <= nc <= size else None

    def offered(r, c, h):  # wall="masked": a translation into the wall is not offered
        return [a for a in range(n_act) if not masked or a in (1, 2) or target(r, c, h, a) is not None]

    def rewarded(r, c, h, visited):  # the rewards of the vision cells holding a goal unvisited in this view
        holds = [any(g in region and not visited[i] for i, g in enumerate(goals)) for region in view(r, c, h)]
        return [cell_r for (_, cell_r), hold in zip(offsets, holds) if hold]

    def step(r, c, h, visited, a):  # the rules: next (r, c, h, visited), reward, terminal
        reward = p.step_reward
        old_view = rewarded(r, c, h, visited) if before else None  # reward_view="before" needs the vision scheme
        if a in (1, 2):  # turns
            h = (h + (1 if a == 2 else -1)) % 4
        elif (cell := target(r, c, h, a)) is not None:
            r, c = cell
        else:
            reward += p.wall_reward
        visited = list(visited)
        for i, g in enumerate(goals):
            if (r, c) == g and not visited[i]:
                visited[i] = True
                reward += p.goal_reward
        if vision_reward:
            for cell_r in old_view if before else rewarded(r, c, h, visited):
                reward += cell_r
        return r, c, h, visited, reward, all(visited)

    out = ReferenceResult([], [], [], [], [], Q)
    for _ in range(n_episodes):
        i = 0 if len(starts) == 1 else int(rng_env.integers(len(starts)))
        r, c, h = starts[i]
        visited = [False] * n_goals
        s = key(r, c, h, visited)
        a = select(s, offered(r, c, h))
        steps, ret, dq_sum, terminal = 0, 0.0, 0.0, False
        while True:
            r, c, h, visited, reward, terminal = step(r, c, h, visited, a)
            s2 = key(r, c, h, visited)
            steps += 1
            truncated = not terminal and steps >= p.max_steps
            a2 = None
            if method == "sarsa" and not terminal:
                a2 = select(s2, offered(r, c, h))
            row2 = Q.setdefault(s2, [0.0] * n_act)
            boot = 0.0 if terminal else max(row2[b] for b in offered(r, c, h)) if method == "q" else row2[a2]
            row = Q[s]
            delta = alpha * (reward + gamma * boot - row[a])
            row[a] += delta
            ret += reward
            dq_sum += abs(delta)
            if terminal or truncated:
                break
            s = s2
            a = a2 if method == "sarsa" else select(s, offered(r, c, h))
        out.steps.append(steps)
        out.returns.append(ret)
        out.sum_abs_dq.append(dq_sum)
        out.n_states.append(len(Q))
        out.success.append(terminal)
    return out
