"""The 3D view of a tab (a world with `map.depth`): its layers (server/live/layers3d/),
its orbit camera with presets, and its panel folder.

The `ClientView` chooses it for a 3D world (and the 2D layers for a 2D one, exactly as
before), switching when a world of the other kind is loaded. The camera orbits freely
(viser's own controls: drag to orbit, right-drag to pan, wheel to zoom); the presets put
it top-down over the map (the 2D view's camera) or oblique from the route's side. The
panel folder "3D view": the field shown (slice at the vehicle's depth, section along
the route, none), the presets, the vehicle's height, and the heights a 3D world adds to
the 2D edits: the selected obstacle's `z_min` / `z_max`, the start's and the goal's
depth. Footprints are drawn with the World tab's tools as in 2D: a click lands where
it meets the surface (use the top-down preset).
"""

from __future__ import annotations

import math
from typing import Any

from server.live.camera import FOV_DEG
from server.live.layers import whole_span
from server.live.layers3d.field import FieldLayer3D, FieldView
from server.live.layers3d.runs import RunsLayer3D
from server.live.layers3d.world import WorldLayer3D
from server.session import edit3d
from server.session.frame import Frame

# The view (server/live/view.py) imports this module, so it is typed here by name only.
ClientView = Any


class Preset:
    TOP = "top-down"
    OBLIQUE = "oblique"


def camera_pose(fr: Frame, preset: str) -> tuple[tuple, tuple, float]:
    """(position, look_at, far plane) of a preset: top-down as the 2D view's camera (the
    whole map in a 16-degree field of view, looking at the surface), or oblique, 35
    degrees down at the water's middle, from the right of the route (start to goal:
    the section along it face on; seamount's from the south-east)."""
    sc = fr.scenario
    m, d = sc.map, sc.map.depth
    cx, cy = m.width / 2, m.height / 2
    span = whole_span(fr)
    dist = span / (2 * math.tan(math.radians(FOV_DEG) / 2))
    if preset == Preset.TOP:
        return (cx, cy - 1e-3 * span, d.top + dist), (cx, cy, d.top), max(1000.0, 2 * dist)
    mid = (d.bottom + d.top) / 2
    r = 1.15 * dist
    # from the route's right-hand side: the section along it seen face on
    route = math.atan2(sc.goal.y - sc.start.y, sc.goal.x - sc.start.x)
    el, az = math.radians(35.0), route - math.pi / 2
    pos = (cx + r * math.cos(el) * math.cos(az), cy + r * math.cos(el) * math.sin(az),
           mid + r * math.sin(el))
    return pos, (cx, cy, mid), max(1000.0, 3 * r)


class View3D:
    def __init__(self, view: ClientView):
        self.view = view
        self.preset = Preset.OBLIQUE
        self.field: FieldLayer3D | None = None
        self._shown_sel: tuple | None = None
        self._panel()

    # -- the layers ------------------------------------------------------------------------
    def layers(self) -> list:
        """Fresh layers for the tab's scene (after a switch to a 3D world)."""
        v = self.view
        mode = self.field.mode if self.field is not None else FieldView.SLICE
        self.field = FieldLayer3D(v.scene, v.state)
        self.field.mode = mode
        self.world_layer = WorldLayer3D(v.scene, v.state)
        self.runs_layer = RunsLayer3D(v.scene, v.state)
        return [self.field, self.world_layer, self.runs_layer]

    def wants_field(self, prev: Frame) -> bool:
        return self.field is not None and self.field.wants_field(prev)

    def show(self, on: bool) -> None:
        self.folder.visible = on

    # -- the camera ------------------------------------------------------------------------
    def set_camera(self, preset: str | None = None) -> None:
        """Put the tab's camera at a preset (the last one chosen by default)."""
        self.preset = preset or self.preset
        pos, look, far = camera_pose(self.view.last_frame, self.preset)
        client = self.view.client
        cam = client.camera
        with client.atomic():
            cam.fov = math.radians(FOV_DEG)
            if cam.far != far:
                cam.far = far
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = pos
            cam.look_at = look

    # -- the panel -------------------------------------------------------------------------
    def _panel(self) -> None:
        gui = self.view.client.gui
        self.folder = gui.add_folder("3D view", visible=False)
        with self.folder:
            self.field_dd = gui.add_dropdown("Field (3D)", tuple(k.value for k in FieldView),
                                             initial_value=FieldView.SLICE.value,
                                             hint="The barrier h the main run knows")
            self.cam_btns = gui.add_button_group("Camera", ("Top-down", "Oblique"))
            self.depth_md = gui.add_markdown("")
            self.zmin_in = gui.add_number("Obstacle z_min (m)", 0.0, step=0.5,
                                          hint="At or below the bottom: from the seabed")
            self.zmax_in = gui.add_number("Obstacle z_max (m)", 0.0, step=0.5,
                                          hint="At or above the surface: to the surface")
            self.height_btn = gui.add_button("Set the selected obstacle's height")
            self.start_z_in = gui.add_number("Start z (m)", 0.0, step=0.5)
            self.goal_z_in = gui.add_number("Goal z (m)", 0.0, step=0.5)
            self.depths_btn = gui.add_button("Set start and goal depth")

        v = self.view

        @self.field_dd.on_update
        async def _(_e) -> None:
            if self.field is not None:
                self.field.set_mode(FieldView(self.field_dd.value))

        @self.cam_btns.on_click
        async def _(_e) -> None:
            preset = Preset.TOP if self.cam_btns.value == "Top-down" else Preset.OBLIQUE
            v.submit(lambda: self.set_camera(preset))

        @self.height_btn.on_click
        async def _(_e) -> None:
            i = v.state.selected
            if i is None:
                v.notices.notify("Height", "Select an obstacle first (the Select tool).",
                                 "yellow")
                return
            lo, hi = float(self.zmin_in.value), float(self.zmax_in.value)
            v.submit(lambda: v.session.world.edit(edit3d.set_height, i, lo, hi))

        @self.depths_btn.on_click
        async def _(_e) -> None:
            zs, zg = float(self.start_z_in.value), float(self.goal_z_in.value)
            v.submit(lambda: v.session.world.edit(edit3d.set_depths, zs, zg))

    def sync(self, fr: Frame) -> None:
        """The folder's numbers from the frame (the panel's period): the vehicle's height,
        the selected obstacle's extent and the start's and goal's depth when they change."""
        sc = fr.scenario
        d = sc.map.depth
        r = fr.readouts
        text = (f"vehicle z = {r['z']:.2f} m (w = {r['w']:+.2f} m/s), goal "
                f"{r['distance_to_goal']:.1f} m away" if "z" in r else "")
        if self.depth_md.content != text:
            self.depth_md.content = text
        i = self.view.state.selected
        key = (fr.world_version, i)
        if key == self._shown_sel:
            return
        self._shown_sel = key
        if i is not None and i < len(sc.obstacles):
            o = sc.obstacles[i]
            lo, hi = getattr(o, "z_min", None), getattr(o, "z_max", None)
            self.zmin_in.value = float(d.bottom if lo is None else lo)
            self.zmax_in.value = float(d.top if hi is None else hi)
        self.start_z_in.value = float(sc.start.z if sc.start.z is not None else d.bottom)
        self.goal_z_in.value = float(sc.goal.z if sc.goal.z is not None else d.bottom)

