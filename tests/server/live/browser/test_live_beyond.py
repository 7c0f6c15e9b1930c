"""The beyond-the-paper layers (issue 12) in what a person sees: each layer's colour
counted in a region of the map, ticked and unticked; the World tab's sliders change the
world (undoable) and what is drawn. With AUV_DOCS_SCREENSHOTS=1 two of them also write
docs/screenshots/beyond.png and beyond-tracks.png (the user guide's pictures)."""

from __future__ import annotations

import json
import math
import os
import shutil

import numpy as np

from tests.server.live.browser.conftest import ROOT, SHOTS
from tests.server.live.browser.test_live_defects import _dismiss, _play_until


# Each layer's colour as Chromium's software WebGL renders it (thin lines blend with the
# ground, so a predicate on the channels, measured on screenshots, not one RGB value).
def _cyan(a):  # current arrows (0, 190, 255): e.g. (95, 199, 225) on water
    return (a[..., 1] - a[..., 0] > 60) & (a[..., 2] - a[..., 0] > 80)


def _lime(a):  # echoes (120, 230, 0): (117, 228, 14)
    return (a[..., 1] > 180) & (a[..., 0] < 170) & (a[..., 2] < 90)


def _pink(a):  # tracks (220, 0, 140): (223, 9, 157); the magenta plan has blue > 200
    return (a[..., 0] > 170) & (a[..., 1] < 100) & (a[..., 2] > 90) & (a[..., 2] < 205)


def _yellow(a):  # the hull ring (255, 220, 0): (223, 218, 128) blended on water
    return (a[..., 0] > 195) & (a[..., 1] > 185) & (a[..., 2] < 165)


def _purple(a):  # the evidence image (150, 40, 200), alpha-blended over the map
    return (a[..., 2] - a[..., 1] > 70) & (a[..., 0] - a[..., 1] > 40) & (a[..., 1] < 120)


def _map(live, img):
    """The map's pixels (the world's rectangle on screen) as int RGB."""
    sc = live.scenario()
    x0, y1 = live.to_px(0.0, 0.0)
    x1, y0 = live.to_px(sc["map"]["width"], sc["map"]["height"])
    return img[int(y0) + 3:int(y1) - 3, int(x0) + 3:int(x1) - 3].astype(int)


def _count(live, pred, img=None):
    return int(pred(_map(live, live.pixels() if img is None else img)).sum())


def _settle(live, ms=1200):
    _dismiss(live)
    live.page.wait_for_timeout(ms)


def _keep(live, name):
    """A screenshot in artifacts/, and with AUV_DOCS_SCREENSHOTS=1 in docs/screenshots/."""
    live.shot(name)
    if os.environ.get("AUV_DOCS_SCREENSHOTS") == "1":
        dest = ROOT / "docs" / "screenshots"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(SHOTS / f"{name}.png", dest / f"{name}.png")


def _set_number(live, label, value):
    """Type a value into a slider's number box (viser draws one beside each slider)."""
    box = live.page.locator(
        f"xpath=//label[normalize-space()='{label}']/ancestor::div[.//input[contains("
        "@class,'NumberInput-input')]][1]//input[contains(@class,'NumberInput-input')]")
    box.fill(str(value))
    box.press("Enter")


def _upload(live, tmp_path, sc):
    path = tmp_path / "world.json"
    path.write_text(json.dumps(sc))
    live.page.locator("input[type=file]").first.set_input_files(str(path))
    live.poll(lambda: live.scenario()["name"] == sc["name"], what="the uploaded world")


def _speed(sc):
    c = (sc.get("environment") or {}).get("current")
    return math.hypot(*c["velocity"]) if c else 0.0


def test_current_arrows_grow_with_the_speed_slider_and_follow_their_switch(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    _settle(live, 600)
    assert _count(live, _cyan) < 30  # still water: no arrows
    live.tab("World")
    _set_number(live, "Current speed (m/s)", 0.3)
    live.poll(lambda: abs(_speed(live.scenario()) - 0.3) < 1e-6, what="a 0.3 m/s current")
    c = live.scenario()["environment"]["current"]["velocity"]
    st, g = live.scenario()["start"], live.scenario()["goal"]
    route = (g["x"] - st["x"], g["y"] - st["y"])
    assert abs(c[0] * route[0] + c[1] * route[1]) < 1e-6  # across the route by default
    slow = live.poll(lambda: (n := _count(live, _cyan)) > 300 and n, what="the arrows")
    _set_number(live, "Current speed (m/s)", 0.9)
    live.poll(lambda: abs(_speed(live.scenario()) - 0.9) < 1e-6, what="a 0.9 m/s current")
    fast = live.poll(lambda: (n := _count(live, _cyan)) > 1.8 * slow and n,
                     what="longer arrows")
    live.shot("beyond-current")
    live.tab("View")
    live.page.get_by_label("Current arrows").uncheck()
    live.poll(lambda: _count(live, _cyan) < 0.05 * fast, what="the arrows hidden")
    live.page.get_by_label("Current arrows").check()
    live.poll(lambda: _count(live, _cyan) > 0.8 * fast, what="the arrows back")
    live.tab("World")  # the slider's edit is undoable like any other
    live.page.get_by_role("button", name="Undo last edit").click()
    live.poll(lambda: abs(_speed(live.scenario()) - 0.3) < 1e-6, what="undone to 0.3")
    live.poll(lambda: _count(live, _cyan) < 0.7 * fast, what="shorter arrows again")


def test_noisy_sonar_shows_its_echoes_and_the_evidence_map(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.tab("Run")
    live.select("Sensing", "local")
    live.poll(lambda: live.scenario()["sensing"]["mode"] == "local", what="local sensing")
    live.tab("World")
    live.select("Sonar noise", "moderate")
    live.poll(lambda: (live.scenario()["sensing"].get("noise") or {}).get("miss_rate")
              == 0.05, what="moderate noise")
    _play_until(live, 3.0, speed="2x")
    st = live.poll(lambda: (s := live.state())["sensing"] and s["sensing"]["echoes"] > 50
                   and s, what="echoes in the last scan")
    assert st["sensing"]["scan"] >= 1
    live.tab("View")
    echoes = live.poll(lambda: (n := _count(live, _lime)) > 200 and n, what="echo points")
    live.page.get_by_label("Sonar echoes (last scan)").uncheck()
    live.poll(lambda: _count(live, _lime) < 0.05 * echoes, what="the echoes hidden")
    ev = live.poll(lambda: (n := _count(live, _purple)) > 150 and n,
                   what="the evidence map over the obstacles the sonar found")
    live.shot("beyond-evidence")
    live.page.get_by_label("Evidence map (log-odds)").uncheck()
    live.poll(lambda: _count(live, _purple) < 0.1 * ev, what="the evidence hidden")
    live.page.get_by_label("Sonar echoes (last scan)").check()
    live.poll(lambda: _count(live, _lime) > 0.8 * echoes, what="the echoes back")


def test_direction_noise_sliders_and_tracking_are_undoable_world_edits(live):
    live.open()
    live.tab("World")
    _set_number(live, "Current speed (m/s)", 0.5)
    live.poll(lambda: abs(_speed(live.scenario()) - 0.5) < 1e-6, what="a 0.5 m/s current")
    live.select("Current direction", "with the route")

    def along(s):  # the current at 0.5 m/s pointing from start to goal
        v, st, g = s["environment"]["current"]["velocity"], s["start"], s["goal"]
        cross = v[0] * (g["y"] - st["y"]) - v[1] * (g["x"] - st["x"])
        ahead = v[0] * (g["x"] - st["x"]) + v[1] * (g["y"] - st["y"])
        return abs(cross) < 1e-6 and ahead > 0 and abs(math.hypot(*v) - 0.5) < 1e-6

    # (polled to the end state: under load the page may still show the speed's edit)
    sc = live.poll(lambda: (s := live.scenario()) and along(s) and s,
                   what="the current along the route")
    v = sc["environment"]["current"]["velocity"]
    _set_number(live, "Range sigma (m)", 0.3)
    live.poll(lambda: (live.scenario()["sensing"].get("noise") or {}).get("range_sigma")
              == 0.3, what="range sigma 0.3 m")
    _set_number(live, "Miss rate", 0.1)
    live.poll(lambda: (live.scenario()["sensing"].get("noise") or {}).get("miss_rate")
              == 0.1, what="a 10 % miss rate")
    live.page.get_by_label("Track movers", exact=True).check()
    live.poll(lambda: live.scenario()["sensing"]["track_movers"], what="tracking on")
    for _ in range(3):  # tracking, miss rate, range sigma, one undo each
        live.page.get_by_role("button", name="Undo last edit").click()
    live.poll(lambda: live.scenario()["sensing"].get("noise") is None
              and not live.scenario()["sensing"]["track_movers"], what="all three undone")
    live.poll(lambda: not live.page.get_by_label("Track movers", exact=True).is_checked(),
              what="the checkbox back with the world")
    assert live.scenario()["environment"]["current"]["velocity"] == v


def _sectors(live, img, cx, cy, r_lo, r_hi, pred):
    """How many of 8 angular sectors around world (cx, cy) hold `pred` pixels between
    r_lo and r_hi metres (an ellipse fills all 8; an arrow or a cross a few)."""
    sc = live.scenario()
    k = live.canvas_box()["height"] / (max(sc["map"]["height"], sc["map"]["width"] / 1.25)
                                       * 1.06)
    px, py = live.to_px(cx, cy)
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    d = np.hypot(xx - px, yy - py)
    hit = pred(img.astype(int)) & (d >= r_lo * k) & (d <= r_hi * k)
    ang = np.arctan2(-(yy - py), xx - px)[hit]
    return len(set(((ang + math.pi) // (math.pi / 4)).astype(int).tolist()))


def test_tracked_movers_show_ellipses_and_velocities_beside_the_truth(live, tmp_path):
    live.open()
    sc = live.scenario()
    sc["name"] = "tracking-wide-noise"
    # noisy detections of the movers (global sensing: the static map stays exact), wide
    # enough that the 2-sigma ellipse spans many pixels
    sc["sensing"].update(mode="global", track_movers=True,
                         noise={"range_sigma": 4.0, "bearing_sigma": 0.1})
    _upload(live, tmp_path, sc)
    live.tab("View")
    live.select("Field layer", "none")
    live.page.get_by_label("Predicted horizon").uncheck()
    # the red trail's blended edges pass for pink: off, however far a slow machine plays
    live.page.get_by_label("Trail").uncheck()
    _play_until(live, 2.0, speed="1x (real time)")
    st = live.poll(lambda: (s := live.state())["sensing"] and s["sensing"]["tracks"] and s,
                   what="tracks")
    _settle(live)
    _keep(live, "beyond-tracks")
    img = live.pixels()
    seen = 0
    for t in st["sensing"]["tracks"]:
        w = np.linalg.eigvalsh(np.asarray(t["cov"]))
        lo, hi = 2 * math.sqrt(w[0]), 2 * math.sqrt(w[1])  # the 2-sigma ellipse's axes
        if lo < 1.0:  # too small to tell from the cross on screen
            continue
        # the true obstacle is drawn beside it: the estimate is near the truth
        assert math.dist((t["x"], t["y"]), (t["true_x"], t["true_y"])) < 3 * hi
        if _sectors(live, img, t["x"], t["y"], 0.8 * lo, 1.2 * hi, _pink) >= 7:
            seen += 1
    assert seen >= 1, st["sensing"]["tracks"]
    total = _count(live, _pink, img)
    live.tab("View")
    live.page.get_by_label("Tracks: estimate, velocity, 2-sigma ellipse").uncheck()
    live.poll(lambda: _count(live, _pink) < 0.05 * total, what="the tracks hidden")


def test_hull_slider_sets_the_radius_and_the_ring_is_drawn(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.page.get_by_label("Sonar disk").uncheck()
    live.tab("World")
    assert _count(live, _yellow) < 20
    _set_number(live, "Hull radius (m)", 2.0)
    live.poll(lambda: live.scenario()["vehicle"]["radius"] == 2.0, what="a 2 m hull")
    st = live.state()
    x0, y0 = live.to_px(st["x"] - 3.0, st["y"] + 3.0)
    x1, y1 = live.to_px(st["x"] + 3.0, st["y"] - 3.0)

    def ring():
        a = live.pixels()[int(y0):int(y1), int(x0):int(x1)].astype(int)
        return int(_yellow(a).sum())
    on = live.poll(lambda: (n := ring()) > 60 and n, what="the hull ring")
    live.tab("View")
    live.page.get_by_label("Hull (vehicle.radius)").uncheck()
    live.poll(lambda: ring() < 0.1 * on, what="the hull hidden")


def test_all_layers_together(live, tmp_path):
    """A cross current, moderate noise in local sensing, tracked movers and a 0.5 m hull
    on the bundled moving-obstacles world: every layer shows at once."""
    live.open()
    sc = live.scenario()
    sc["name"] = "beyond-the-paper"
    sc["sensing"].update(mode="local", track_movers=True, noise={
        "range_sigma": 0.2, "bearing_sigma": 0.01, "miss_rate": 0.05, "false_rate": 0.001})
    sc["environment"] = {"current": {"kind": "uniform", "velocity": [0.2, -0.2]}}
    sc["vehicle"] = {"radius": 0.5}
    _upload(live, tmp_path, sc)
    live.tab("View")
    live.select("Field layer", "none")
    _play_until(live, 16.0, speed="5x")
    live.poll(lambda: live.state()["sensing"]["tracks"], what="a track")
    _settle(live, 1500)
    img = live.pixels()
    for name, pred, n in (("current", _cyan, 300), ("echoes", _lime, 200),
                          ("tracks", _pink, 20), ("hull", _yellow, 15)):
        assert _count(live, pred, img) > n, name
    live.tab("World")  # the picture shows the sliders beside the map
    live.page.get_by_text("Current, noise, hull").first.scroll_into_view_if_needed()
    _settle(live, 600)
    _keep(live, "beyond")
