# V+T(L)+S+F@probe: the side camera and the lift probe's left print, shear field and pad forces
name: vision_probe_touch_left_shear_force
modalities: [probe_force, probe_shear_left, probe_touch_left, vision]
