# V+F: the side camera plus the two measured pad forces: vision can tell which object (its mass), the force how
# hard it is held, the two things the friction law needs (lightning_module.studies.grip_causes' Coulomb rule)
name: vision_force
modalities: [force, vision]
