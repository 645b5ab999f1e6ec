"""What the scoring policies share: supports over image columns, and ranking by score."""

from __future__ import annotations

import numpy as np

from staxbt.world.action import Action


def prefix_sums(p: np.ndarray) -> np.ndarray:
    """Prefix sums of a 1-D distribution over columns, with a leading 0."""
    return np.concatenate([[0.0], np.cumsum(p)])


def column_support(prefix: np.ndarray, columns: tuple[int, int] | None) -> float:
    """sum of the distribution over columns [l, r] from its prefix sums (0 for no columns)."""
    if columns is None:
        return 0.0
    first, last = columns
    return float(prefix[last + 1] - prefix[first])


def rank_by(actions: list[Action], scores: np.ndarray,
            rng: np.random.Generator | None = None) -> list[Action]:
    """Best first. Among equal positive scores a push (one motion) comes before a suction move
    (four); otherwise equal scores keep the generator's order, or a random one from ``rng``
    (a tie at zero, no action reducing anything, is then not broken the same way every step).
    """
    tie = rng.permutation(len(scores)) if rng is not None else np.arange(len(scores))
    suction = np.array([a.is_suction for a in actions], bool) & (scores > 1e-9)
    order = np.lexsort((tie, suction, -np.round(scores, 9)))
    return [actions[i] for i in order]
