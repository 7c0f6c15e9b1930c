"""Fast-marching fields on the grid: arrival time to the goal and the barrier h."""
