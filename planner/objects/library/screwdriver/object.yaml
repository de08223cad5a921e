# The paper's screwdriver (section 5) in the tool stand: a yellow plastic handle with a steel
# shaft. The visible round shaft is visual only; a hidden square steel peg carries the shaft's
# mass and sits in the stand's square socket (box contacts rest stably; a round tip balances).
name: screwdriver
description: Flat-blade screwdriver standing in the tool stand, handle up.
rests_on: stand
stand_peg: shaft_collision
mass_kg: 0.139
friction: 0.6
grasp_site_m: [0.0, 0.0, 0.085]
textures:
  handle: {pattern: blobs, seed: 106, base_rgb: [230, 190, 40], specular: 0.1}
  shaft: {pattern: blobs, seed: 107, base_rgb: [190, 190, 200], specular: 0.3}
parts:
  - {name: shaft, type: cylinder, fromto_m: [0, 0, -0.005, 0, 0, 0.035], size_m: [0.0045],
     texture: shaft, collides: false}
  - {name: handle, type: cylinder, fromto_m: [0, 0, 0.035, 0, 0, 0.135], size_m: [0.016],
     texture: handle, density_kg_m3: 1100.0}
  - {name: handle_cap, type: sphere, pos_m: [0, 0, 0.135], size_m: [0.016], texture: handle,
     density_kg_m3: 1100.0}
  - {name: shaft_collision, type: box, pos_m: [0, 0, 0.01], size_m: [0.0045, 0.0045, 0.025],
     visible: false, density_kg_m3: 7800.0, friction: 0.3}
