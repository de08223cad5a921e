# A spice tin standing on the table (no stand). tin-red and tin-blue are the same tin but for
# the label on its right face (-y), which the head camera sees edge-on from behind while the tin
# stands; toppled to the robot's left (the topple action), the tin lies with that face up.
name: tin-blue
description: Upright spice tin on the table, 3.6 x 2.8 x 18 cm; its right-side label is blue.
rests_on: table
mass_kg: 0.2
friction: 0.5
grasp_site_m: [0.0, 0.0, 0.09]
textures:
  tin: {pattern: blobs, seed: 301, base_rgb: [60, 140, 90], specular: 0.2}
  label: {pattern: blobs, seed: 303, base_rgb: [40, 60, 220], specular: 0.1}
parts:
  - {name: body, type: box, pos_m: [0, 0, 0.09], size_m: [0.018, 0.014, 0.09], texture: tin}
  - {name: label, type: box, pos_m: [0, -0.0142, 0.09], size_m: [0.017, 0.0002, 0.08],
     texture: label, collides: false}
