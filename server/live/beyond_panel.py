"""The panel's beyond-the-paper section: in the World tab, the current's speed and
direction, the sonar's noise, mover tracking and the hull radius, each a pure world edit
(`server.session.world_edit`, undoable; the run goes on in the edited world from the next step,
as after any edit); in the View tab, the switches of the current, echo, evidence, track
and hull layers with the current's legend. Slider ranges are the scenario model's own
bounds (capped where a slider would be unusable)."""

from __future__ import annotations

import math
from typing import Any

from planner.contract.extras import SonarNoise, VehicleSpec
from planner.contract.scenario import Scenario
from server.live.layers.overlays import LAYERS, Overlays
from server.session import world_edit as we
from server.session.frame import Frame

# The view (server/live/view.py) imports the panel, which imports this: typed by name.
ClientView = Any

MAX_CURRENT = 1.0  # m/s: the slider's top (the file allows up to 100 m/s a component)


def bound(model: type, name: str, cap: float) -> float:
    """The upper bound (`le`) a pydantic model sets on a field, at most `cap`."""
    for m in model.model_fields[name].metadata:
        le = getattr(m, "le", None)
        if le is not None:
            return min(float(le), cap)
    return cap


def noise_level(sc: Scenario) -> str:
    """The World tab's name of the world's noise: a preset, or "custom"."""
    n = sc.sensing.noise
    d = None if n is None else n.model_dump(mode="json")
    for name, preset in we.noise_presets().items():
        if d == preset or (preset is None and d is not None and not any(d.values())):
            return name
    return "custom (from the file)"


def nearest_direction(sc: Scenario) -> str:
    c = sc.environment.current
    if c is None or c.kind != "uniform" or not any(c.velocity):
        return next(iter(we.CURRENT_DIRECTIONS))
    route = math.atan2(sc.goal.y - sc.start.y, sc.goal.x - sc.start.x)
    a = math.atan2(c.velocity[1], c.velocity[0]) - route
    return min(we.CURRENT_DIRECTIONS, key=lambda k: abs(math.remainder(
        a - we.CURRENT_DIRECTIONS[k], 2 * math.pi)))


class BeyondControls:
    def __init__(self, view: ClientView):
        self.view = view
        self.gui = view.client.gui
        self.overlays = Overlays()
        self._world = -1
        self.layer_cb: dict[str, Any] = {}

    def world_section(self, fr: Frame) -> None:
        gui, sc = self.gui, fr.scenario
        with gui.add_folder("Current, noise, hull"):
            self.speed_sl = gui.add_slider(
                "Current speed (m/s)", 0.0, MAX_CURRENT, 0.05,
                round(min(we.current_speed(sc), MAX_CURRENT), 2),
                hint="0: still water. A vortex or a grid keeps its shape, scaled")
            self.dir_dd = gui.add_dropdown("Current direction", tuple(we.CURRENT_DIRECTIONS),
                                           initial_value=nearest_direction(sc))
            levels = (*we.noise_presets(), "custom (from the file)")
            self.noise_dd = gui.add_dropdown(
                "Sonar noise", levels, initial_value=noise_level(sc),
                hint="moderate: 0.2 m, 0.01 rad, 5 % misses, 0.1 % false echoes; high: "
                "0.5 m, 0.03 rad, 15 %, 0.5 %. The evidence map needs local sensing")
            n = sc.sensing.noise
            self.sigma_sl = gui.add_slider(
                "Range sigma (m)", 0.0, bound(SonarNoise, "range_sigma", 2.0), 0.05,
                n.range_sigma if n else 0.0)
            self.miss_sl = gui.add_slider("Miss rate", 0.0, bound(SonarNoise, "miss_rate", 1.0),
                                          0.01, n.miss_rate if n else 0.0)
            self.track_cb = gui.add_checkbox("Track movers", sc.sensing.track_movers,
                                             hint="Estimate moving obstacles' velocities "
                                             "from detections (a Kalman filter per track)")
            self.hull_sl = gui.add_slider("Hull radius (m)", 0.0,
                                          bound(VehicleSpec, "radius", 5.0), 0.05,
                                          min(sc.vehicle.radius, 5.0))
        self._wire_world()

    def view_section(self) -> None:
        gui = self.gui
        sc = self.view.scenario
        for name, label in LAYERS.items():
            cb = gui.add_checkbox(label, self.overlays.shown(name, sc))
            self.layer_cb[name] = cb

            def make(name=name, cb=cb):
                async def on(e) -> None:
                    if e.client is not None:  # the user's tick, not the panel's own sync
                        self.overlays.choose(name, cb.value, self.view.scenario)
                return on
            cb.on_update(make())
        self.legend_md = gui.add_markdown("")

    def current_legend(self, text: str) -> None:
        if hasattr(self, "legend_md"):
            self.legend_md.content = text

    def _wire_world(self) -> None:
        v, s, sub = self.view, self.view.session, self.view.submit

        def user(handle, apply) -> None:
            async def cb(e) -> None:
                if e.client is not None:  # programmatic syncs change nothing
                    sub(apply)
            handle.on_update(cb)

        def current() -> None:
            speed, d = float(self.speed_sl.value), self.dir_dd.value
            sc = v.scenario
            c = sc.environment.current
            same_dir = c is None or c.kind != "uniform" or nearest_direction(sc) == d
            if abs(speed - we.current_speed(sc)) > 1e-6 or not same_dir:
                s.world.edit(we.set_current, speed, d)

        def noise_preset() -> None:
            level = self.noise_dd.value
            presets = we.noise_presets()
            if level in presets and level != noise_level(v.scenario):
                s.world.edit(we.set_noise, presets[level])

        def noise_slider() -> None:
            n = v.scenario.sensing.noise
            d = n.model_dump(mode="json") if n is not None else \
                SonarNoise().model_dump(mode="json")
            new = {**d, "range_sigma": float(self.sigma_sl.value),
                   "miss_rate": float(self.miss_sl.value)}
            if new != d:
                s.world.edit(we.set_noise, None if not any(new.values()) else new)

        def track() -> None:
            on = bool(self.track_cb.value)
            if on != v.scenario.sensing.track_movers:
                s.world.edit(we.set_track_movers, on)

        def hull() -> None:
            r = float(self.hull_sl.value)
            if abs(r - v.scenario.vehicle.radius) > 1e-9:
                try:
                    s.world.edit(we.set_hull, r)
                finally:
                    self.sync(v.frame())  # a refused hull springs back
        for h, fn in ((self.speed_sl, current), (self.dir_dd, current),
                      (self.noise_dd, noise_preset), (self.sigma_sl, noise_slider),
                      (self.miss_sl, noise_slider), (self.track_cb, track),
                      (self.hull_sl, hull)):
            user(h, fn)

    def sync(self, fr: Frame) -> None:
        """Widgets back to the world's values (after a load, an undo, a refusal)."""
        sc = fr.scenario
        self.speed_sl.value = round(min(we.current_speed(sc), MAX_CURRENT), 2)
        if sc.environment.current is not None:
            self.dir_dd.value = nearest_direction(sc)
        self.noise_dd.value = noise_level(sc)
        n = sc.sensing.noise
        self.sigma_sl.value = n.range_sigma if n else 0.0
        self.miss_sl.value = n.miss_rate if n else 0.0
        self.track_cb.value = sc.sensing.track_movers
        self.hull_sl.value = min(sc.vehicle.radius, self.hull_sl.max)

    def update(self, fr: Frame) -> None:
        """On a new world: the widgets and the layer switches follow it."""
        for name, cb in self.layer_cb.items():
            on = self.overlays.shown(name, fr.scenario)
            if cb.value != on:
                cb.value = on
        if fr.world_version != self._world:
            self._world = fr.world_version
            self.sync(fr)
