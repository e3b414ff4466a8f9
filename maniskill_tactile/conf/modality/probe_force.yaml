# F@probe: the two pad forces read by the lift probe (after a ~1 cm lift, the object hanging in the hand)
name: probe_force
modalities: [probe_force]
