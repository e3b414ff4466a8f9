# T(L)+F@probe: the left pad's print and both pad forces at the lift probe
name: probe_touch_left_force
modalities: [probe_force, probe_touch_left]
