"""The robot and its dynamics: SEA parameters, model, shaping (eq. 5-12, 22), schedules, plant (eq. 13-15)."""
