"""The 3D view's layers (a world with `map.depth`; server/live/view3d.py composes them):
`world` (seabed mesh, obstacles as solids, start and goal), `runs` (vehicles, trails,
the predicted horizon, the sonar volume), `field` (the barrier's slice or section),
each `update(frame) -> bool` as the 2D layers (server/live/layers/); `geometry` the
pure numpy builders they draw."""
