# T(L)+S+F@probe: the left print, its shear field (weight and moment carried by the pad) and both pad forces at the lift probe
name: probe_touch_left_shear_force
modalities: [probe_force, probe_shear_left, probe_touch_left]
