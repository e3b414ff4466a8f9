# V+T(L)+F: the side camera, left tactile and the two measured pad forces: what touch adds to V+F (issue 32's gap)
name: vision_touch_left_force
modalities: [force, touch_left, vision]
