# V+H: the side camera plus the commanded hold force (keys.HOLD_FORCE): as V+F, but the force is the command the
# robot sends, not the pads' reading, which scatters around it (a heavy object leans on one pad). It is the input a
# squeeze test's levels differ in: grasp selection asks "does this grasp hold at 2 N?" (hold_forces)
name: vision_hold
modalities: [hold, vision]
