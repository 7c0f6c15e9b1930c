"""The known map from noisy sonar scans: log-odds occupancy on the field grid.

Every scan updates each node within range: + `l_hit` where an echo landed, `l_miss`
(negative) elsewhere, clamped to [l_min, l_max]. A node counts as a known obstacle when
its log-odds exceed `threshold`. The defaults make the two failure modes of a raw
sonar map temporary:

- one false echo (+0.85) stays below the threshold (1.0), and the next scan's miss
  (-0.85) takes it back to 0: only echoes in the same node in consecutive scans mark
  it, so one false echo never walls off a channel;
- a node seen as occupied for a few scans sits at up to 3.5, so one miss leaves it
  occupied: it takes three consecutive misses to open a wall.

Unscanned nodes stay at 0 (unknown), which the planner treats as water, as it treats
unseen nodes with a perfect sonar.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EvidenceParams:
    """Log-odds increments and bounds of the evidence map."""

    l_hit: float = 0.85
    """Added where an echo lands (logit 0.7)."""
    l_miss: float = -0.85
    """Added at a scanned node without an echo (logit 0.3)."""
    l_min: float = -2.0
    """Lower clamp: free water never becomes 'certain' beyond recall."""
    l_max: float = 3.5
    """Upper clamp: bounds how many misses it takes to clear a node."""
    threshold: float = 1.0
    """A node is a known obstacle above this log-odds (more than one echo)."""


@dataclass
class EvidenceMap:
    """Log-odds occupancy (ny, nx) on the node grid; 0 = unknown."""

    shape: tuple[int, int]
    params: EvidenceParams = EvidenceParams()

    def __post_init__(self) -> None:
        self.logodds = np.zeros(self.shape)

    def update(self, scanned: np.ndarray, hits: np.ndarray) -> np.ndarray:
        """Fold one scan in: `scanned` flat node indices within range, `hits` flat
        indices where echoes landed (repeats count once). Returns the occupancy."""
        p = self.params
        flat = self.logodds.ravel()
        hit = np.zeros(flat.size, bool)
        hit[hits] = True
        miss = np.zeros(flat.size, bool)
        miss[scanned] = True
        miss &= ~hit
        flat[miss] += p.l_miss
        flat[hit] += p.l_hit
        np.clip(flat, p.l_min, p.l_max, out=flat)
        return self.occupied()

    def occupied(self) -> np.ndarray:
        return self.logodds > self.params.threshold
