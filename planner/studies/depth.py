"""`auv-sandbox study depth`: over or around (issue 22, docs/depth.md).

On generated 3D worlds (planner/worlds/depth.py `over_or_around`: a seamount or a wall
across the route, its top 1-7 m below the surface, the vehicle starting and ending at
8 m depth), MPC-FMCBF plans in 3D, and again on the 2D world at the start's depth
(`slice_at`), where the obstacle is its cut at that depth and the vehicle keeps the
depth. A 3D run goes *over* when its path passes above that cut (a point of its
trajectory lies inside the 2D world's obstacles), *around* otherwise. Reported, per
kind and in all: how often it goes over (Wilson 95 % intervals), by the obstacle's
headroom (its top's depth) and size (a mount's foot radius, a wall's length); and what
the 3D planner gains on the worlds both reached, path length (2D - 3D, m), travel time
(2D - 3D, s) and minimum clearance (3D - 2D, m; the 2D run's path measured, at its
depth, against the 3D world's obstacles, the seabed and the surface included), with
Student-t 95 % intervals, for the runs that went over and those that went around. Every
sentence of the report is built from the rows (`report`); `figures` draws them. Writes
results.json (the rows), summary.json, report.md and the figures into the output folder.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from planner.contract.scenario import dumps_scenario
from planner.studies.compare import mean_ci, wilson
from planner.worlds.depth import HEADROOM, KINDS, START_Z, over_or_around, slice_at

PLANNER = "mpc-fmcbf"
WALL_LIMIT_S = 600.0
HEADROOM_BINS = (1.0, 3.0, 5.0, 7.0)  # m: the headroom's three bins


def tasks(n: int, kinds: tuple[str, ...] = KINDS) -> list[tuple[dict, Any, Any]]:
    """Per world (kind, seed 0..n-1): its description, the 3D task and the 2D one."""
    from planner.sim.run import RunTask

    out = []
    for kind in kinds:
        for seed in range(n):
            sc = over_or_around(kind, seed)
            flat = slice_at(sc)
            meta = dict(sc.metadata)
            out.append((meta, RunTask(dumps_scenario(sc), PLANNER, {}, {"dims": 3}, True,
                                      WALL_LIMIT_S),
                        RunTask(dumps_scenario(flat), PLANNER, {}, {"dims": 2}, True,
                                WALL_LIMIT_S)))
    return out


def went_over(row3: dict[str, Any], flat) -> bool:
    """Whether the 3D run's path passes above the 2D world's obstacles."""
    from planner.world.geometry import static_union

    tr = row3["trajectory"]
    inside = static_union(flat).contains(np.asarray(tr["x"]), np.asarray(tr["y"]))
    return bool(np.any(inside))


def _brief(row: dict[str, Any]) -> dict[str, Any]:
    keys = ("status", "reached", "collided", "path_length", "travel_time", "min_clearance",
            "min_depth_clearance")
    return {k: row.get(k) for k in keys}


def clearance_in_3d(sc, row2: dict[str, Any]) -> float:
    """The exact clearance of a 2D run's path, held at the start's depth, from the 3D
    world's obstacles (seabed, surface and all): what it kept in the true world."""
    from planner.sim.world3d import World3D

    tr = row2["trajectory"]
    xyz = np.column_stack([tr["x"], tr["y"], np.full(len(tr["x"]), sc.start.z)])
    clear, _, _ = World3D.build(sc).clearance(xyz, np.asarray(tr["t"]))
    return round(clear, 4)


def record(meta: dict, row3: dict, row2: dict) -> dict[str, Any]:
    """One world's row of the study (the 2D run's clearance measured in the 3D world)."""
    sc = over_or_around(meta["kind"], meta["seed"])
    flat = slice_at(sc)
    rec = {**meta, "3d": _brief(row3), "2d": _brief(row2),
           "rise_m": round(max(row3["trajectory"]["z"]) - START_Z, 3)}
    rec["2d"]["min_clearance_3d_world"] = clearance_in_3d(sc, row2)
    rec["went"] = ("over" if went_over(row3, flat) else "around") if row3["reached"] \
        else "failed"
    if row3["reached"] and row2["reached"]:
        rec["gain"] = {"path_length": round(row2["path_length"] - row3["path_length"], 4),
                       "travel_time": round(row2["travel_time"] - row3["travel_time"], 4),
                       "min_clearance": round(row3["min_clearance"]
                                              - rec["2d"]["min_clearance_3d_world"], 4)}
    return rec


def run_study(n: int, out: Path, workers: int = 1, kinds: tuple[str, ...] = KINDS,
              progress: bool = False) -> dict[str, Any]:
    """Run the study's 2 x n x len(kinds) runs and write its outputs; returns the summary."""
    from planner.sim.run import run_tasks

    ts = tasks(n, kinds)
    flat_tasks = [t for _, t3, t2 in ts for t in (t3, t2)]

    def tick(done: int, total: int) -> None:
        if progress:
            print(f"\r  {done}/{total} runs", end="", flush=True)

    rows = run_tasks(flat_tasks, workers, tick)
    if progress:
        print()
    records = [record(meta, rows[2 * i], rows[2 * i + 1]) for i, (meta, _, _) in enumerate(ts)]
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(records, indent=1) + "\n")
    summary = summarise(records)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(report(summary))
    figures(records, out)
    examples(records, out)
    return summary


def _rate(recs: list[dict]) -> dict[str, Any]:
    done = [r for r in recs if r["went"] != "failed"]
    k = sum(r["went"] == "over" for r in done)
    p, lo, hi = wilson(k, len(done))
    return {"over": k, "n": len(done), "failed": len(recs) - len(done),
            "p": None if math.isnan(p) else round(p, 4),
            "ci": None if math.isnan(p) else [round(lo, 4), round(hi, 4)]}


def _gains(recs: list[dict]) -> dict[str, Any]:
    out: dict[str, Any] = {"n": sum("gain" in r for r in recs)}
    for key in ("path_length", "travel_time", "min_clearance"):
        ci = mean_ci([r["gain"][key] for r in recs if "gain" in r])
        out[key] = None if ci is None else [round(v, 4) for v in ci]
    return out


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates of going over (in all, per kind, per headroom bin and kind) and the gains
    per outcome."""
    s: dict[str, Any] = {"worlds": len(records), "planner": PLANNER, "all": _rate(records),
                         "kinds": {}, "headroom_bins": [], "gains": {}}
    for kind in sorted({r["kind"] for r in records}):
        rk = [r for r in records if r["kind"] == kind]
        sizes = [r["size_m"] for r in rk if r["went"] == "over"], \
            [r["size_m"] for r in rk if r["went"] == "around"]
        s["kinds"][kind] = {**_rate(rk), "median_size_over": _median(sizes[0]),
                            "median_size_around": _median(sizes[1])}
    edges = HEADROOM_BINS
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        last = hi == edges[-1]
        for kind in sorted({r["kind"] for r in records}):
            rb = [r for r in records if r["kind"] == kind
                  and (lo <= r["headroom_m"] < hi or (last and r["headroom_m"] == hi))]
            s["headroom_bins"].append({"kind": kind, "headroom": [lo, hi], **_rate(rb)})
    for went in ("over", "around"):
        s["gains"][went] = _gains([r for r in records if r["went"] == went])
    s["collisions_3d"] = sum(bool(r["3d"]["collided"]) for r in records)
    s["collisions_2d"] = sum(bool(r["2d"]["collided"]) for r in records)
    s["reached_2d"] = sum(bool(r["2d"]["reached"]) for r in records)
    return s


def _median(v: list[float]) -> float | None:
    return round(float(np.median(v)), 3) if v else None


def _pct(rate: dict[str, Any]) -> str:
    if rate["p"] is None:
        return "no runs"
    lo, hi = rate["ci"]
    return f"{rate['over']} of {rate['n']} ({100 * rate['p']:.0f} %, 95 % CI {100 * lo:.0f}-" \
           f"{100 * hi:.0f} %)"


def _ci(v: list[float] | None, unit: str) -> str:
    if v is None:
        return "no pair"
    m, lo, hi = v
    return f"{m:+.2f} {unit} [{lo:+.2f}, {hi:+.2f}]"


def report(s: dict[str, Any]) -> str:
    """The study's report, every figure and sentence from the summary."""
    lines = ["# Over or around: MPC-FMCBF in 3D against the 2D planner at the start's depth",
             "", f"{s['worlds']} generated worlds ({', '.join(sorted(s['kinds']))}), "
             f"{PLANNER} with its defaults. The 3D planner went over the obstacle in "
             f"{_pct(s['all'])} of the worlds it crossed"
             + (f"; {s['all']['failed']} 3D runs did not reach the goal." if s['all']['failed']
                else "; every 3D run reached the goal.")
             + f" 3D collisions: {s['collisions_3d']}; the 2D planner reached "
             f"{s['reached_2d']} of {s['worlds']} and collided in {s['collisions_2d']}.", ""]
    lines += ["| kind | went over | median size, over (m) | median size, around (m) |",
              "| --- | --- | --- | --- |"]
    for kind, r in s["kinds"].items():
        what = "foot radius" if kind == "mount" else "length"
        lines.append(f"| {kind} ({what}) | {_pct(r)} | {r['median_size_over']} | "
                     f"{r['median_size_around']} |")
    lines += ["", "By headroom (the obstacle's top below the surface):", "",
              "| kind | headroom (m) | went over |", "| --- | --- | --- |"]
    for b in s["headroom_bins"]:
        lines.append(f"| {b['kind']} | {b['headroom'][0]:g}-{b['headroom'][1]:g} | {_pct(b)} |")
    lines += ["", "What the 3D planner gained over the 2D one, on the worlds both reached "
              "(mean and Student-t 95 % interval; positive is better for 3D):", "",
              "| went | worlds | path length (2D - 3D) | travel time (2D - 3D) | "
              "min clearance (3D - 2D) |", "| --- | --- | --- | --- | --- |"]
    for went, g in s["gains"].items():
        lines.append(f"| {went} | {g['n']} | {_ci(g['path_length'], 'm')} | "
                     f"{_ci(g['travel_time'], 's')} | {_ci(g['min_clearance'], 'm')} |")
    lines += ["", _finding(s), ""]
    return "\n".join(lines)


def _finding(s: dict[str, Any]) -> str:
    """The sentence that reads the headroom table: where going over is most and least
    common, measured."""
    bins = [b for b in s["headroom_bins"] if b["p"] is not None]
    if not bins:
        return "No world was crossed."
    hi = max(bins, key=lambda b: b["p"])
    lo = min(bins, key=lambda b: b["p"])
    over = s["gains"]["over"]
    text = (f"Going over was most common for {hi['kind']}s with {hi['headroom'][0]:g}-"
            f"{hi['headroom'][1]:g} m of headroom ({100 * hi['p']:.0f} %) and least common "
            f"for {lo['kind']}s with {lo['headroom'][0]:g}-{lo['headroom'][1]:g} m "
            f"({100 * lo['p']:.0f} %).")
    if over["path_length"] is not None:
        m = over["path_length"][0]
        text += (f" Where it went over, the 3D path was {abs(m):.2f} m "
                 f"{'shorter' if m >= 0 else 'longer'} on average than the 2D one")
        c = over["min_clearance"]
        if c is not None:
            text += (f", its clearance {abs(c[0]):.2f} m "
                     f"{'larger' if c[0] >= 0 else 'smaller'}")
        text += "."
    return text


def figures(records: list[dict[str, Any]], out: Path) -> None:
    """over_or_around.png (headroom against size, by outcome and kind) and gains.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = sorted({r["kind"] for r in records})
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.5 * len(kinds), 4.2), squeeze=False)
    style = {"over": ("^", "tab:blue"), "around": ("o", "tab:orange"), "failed": ("x", "red")}
    for ax, kind in zip(axes[0], kinds, strict=True):
        for went, (mk, col) in style.items():
            rk = [r for r in records if r["kind"] == kind and r["went"] == went]
            if rk:
                ax.scatter([r["size_m"] for r in rk], [r["headroom_m"] for r in rk], marker=mk,
                           color=col, label=f"{went} ({len(rk)})")
        ax.set_xlabel("foot radius (m)" if kind == "mount" else "wall length (m)")
        ax.set_ylabel("headroom: the top's depth (m)")
        ax.set_ylim(0, HEADROOM[1] + 0.5)
        ax.set_title(f"{kind}: where the 3D planner went over")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "over_or_around.png", dpi=90)
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    keys = (("path_length", "path length 2D - 3D (m)"), ("travel_time", "time 2D - 3D (s)"),
            ("min_clearance", "clearance 3D - 2D (m)"))
    for ax, (key, label) in zip(axes, keys, strict=True):
        for i, went in enumerate(("over", "around")):
            vals = [r["gain"][key] for r in records if r["went"] == went and "gain" in r]
            if not vals:
                continue
            ax.scatter(np.full(len(vals), i) + np.linspace(-0.15, 0.15, len(vals)), vals,
                       s=8, color=style[went][1], alpha=0.6)
            ci = mean_ci(vals)
            ax.errorbar([i + 0.3], [ci[0]], yerr=[[ci[0] - ci[1]], [ci[2] - ci[0]]], fmt="s",
                        color="black", capsize=4)
        ax.axhline(0, color="gray", lw=0.8)
        ax.set_xticks([0, 1], ["over", "around"])
        ax.set_ylabel(label)
    fig.suptitle("What the 3D planner gained (dots: worlds; squares: mean, 95 % CI)")
    fig.tight_layout()
    fig.savefig(out / "gains.png", dpi=90)
    plt.close(fig)


def examples(records: list[dict[str, Any]], out: Path) -> list[Path]:
    """example_over.png and example_around.png: of each outcome the world with the most
    headroom (over) or the least (around), run again in 3D and in 2D at the start's
    depth: the plan view with both paths, the section along the 3D one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.sim.simulation3d import make_simulation
    from planner.studies.depth_plot import plan_view, section_view

    written = []
    for went, pick in (("over", max), ("around", min)):
        rk = [r for r in records if r["went"] == went]
        if not rk:
            continue
        r = pick(rk, key=lambda q: q["headroom_m"])
        sc = over_or_around(r["kind"], r["seed"])
        sim3, sim2 = make_simulation(sc), make_simulation(slice_at(sc))
        sim3.run()
        sim2.run()
        fig, (a, b) = plt.subplots(1, 2, figsize=(13, 4.6), dpi=90)
        plan_view(a, sim3)
        a.plot(sim2.trajectory.x, sim2.trajectory.y, color="black", lw=1.2, ls=":",
               label="2D at the start's depth")
        a.legend(loc="upper left", fontsize=7)
        section_view(b, sim3)
        fig.suptitle(f"{sc.name}: went {went} (headroom {r['headroom_m']:.2f} m, size "
                     f"{r['size_m']:.1f} m); 3D {r['3d']['path_length']:.1f} m, 2D "
                     f"{r['2d']['path_length']:.1f} m", fontsize=10)
        fig.tight_layout()
        path = out / f"example_{went}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
