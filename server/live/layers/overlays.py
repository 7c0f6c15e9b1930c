"""The switches of the beyond-the-paper layers (current, sonar echoes, evidence map,
tracks, hull): each is on by default exactly when the world uses its feature, until the
user ticks or unticks it; a world that gains or loses the feature goes back to that
default."""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.contract.scenario import Scenario

LAYERS = {
    "current": "Current arrows",
    "detections": "Sonar echoes (last scan)",
    "evidence": "Evidence map (log-odds)",
    "tracks": "Tracks: estimate, velocity, 2-sigma ellipse",
    "hull": "Hull (vehicle.radius)",
}


def uses(name: str, sc: Scenario) -> bool:
    """Whether the world uses the feature layer `name` draws."""
    s = sc.sensing
    noisy_map = s.noise is not None and s.mode == "local"
    return {"current": sc.environment.current is not None,
            "detections": noisy_map, "evidence": noisy_map,
            "tracks": s.track_movers and any(getattr(o, "velocity", None)
                                             for o in sc.obstacles),
            "hull": sc.vehicle.radius > 0}[name]


@dataclass
class Overlays:
    """One tab's ticks of these layers (None: the default, the feature's use)."""

    chosen: dict[str, bool] = field(default_factory=dict)
    _used: dict[str, bool] = field(default_factory=dict)
    version: int = 0  # bumped on every change, so layers redraw what depends on it

    def shown(self, name: str, sc: Scenario) -> bool:
        used = uses(name, sc)
        if self._used.get(name, used) != used:  # the feature came or went: the default
            self.chosen.pop(name, None)
        self._used[name] = used
        return self.chosen.get(name, used)

    def choose(self, name: str, on: bool, sc: Scenario) -> None:
        if self.shown(name, sc) != on:
            self.chosen[name] = on
            self.version += 1
