"""The task: obstacle-avoidance scenarios (layout, routes, evaluation settings) (layer 1)."""
