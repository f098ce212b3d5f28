"""Heartbeat turns: each item once per period, the items spread over it."""

from __future__ import annotations

import numpy as np

from shared.turns import Turns


def test_each_item_has_one_turn_a_period_and_the_turns_are_spread() -> None:
    turns = Turns(50, 1.0)
    ticks = [turns.due(100.0 + 0.01 * k) for k in range(300)]  # 3 s at 100 Hz
    per_item = np.sum(ticks, axis=0)
    assert set(per_item.tolist()) == {3}                     # every item three times in three periods
    assert max(int(t.sum()) for t in ticks) <= 1             # never two in one tick: no burst
    assert ticks[0][0] and not ticks[0][1:].any()            # the first turn is now, for the first item only
