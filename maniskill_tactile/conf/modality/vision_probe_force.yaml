# V+F@probe: the side camera (before the lift) and the probe's pad forces
name: vision_probe_force
modalities: [probe_force, vision]
