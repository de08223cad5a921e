# A look-alike of the screwdriver: the same yellow handle, a thin pointed steel awl instead of
# the flat-blade shaft. From the head camera only the few millimetres of steel above the stand's
# post differ.
name: awl
description: Awl standing in the tool stand, handle up; the screwdriver's handle, a needle tip.
rests_on: stand
stand_peg: peg
mass_kg: 0.139
friction: 0.6
grasp_site_m: [0.0, 0.0, 0.085]
textures:
  handle: {pattern: blobs, seed: 106, base_rgb: [230, 190, 40], specular: 0.1}
  steel: {pattern: blobs, seed: 107, base_rgb: [190, 190, 200], specular: 0.3}
parts:
  - {name: needle, type: capsule, fromto_m: [0, 0, -0.005, 0, 0, 0.035], size_m: [0.002],
     texture: steel, collides: false}
  - {name: handle, type: cylinder, fromto_m: [0, 0, 0.035, 0, 0, 0.135], size_m: [0.016],
     texture: handle, density_kg_m3: 1100.0}
  - {name: handle_cap, type: sphere, pos_m: [0, 0, 0.135], size_m: [0.016], texture: handle,
     density_kg_m3: 1100.0}
  - {name: peg, type: box, pos_m: [0, 0, 0.01], size_m: [0.0045, 0.0045, 0.025], visible: false,
     density_kg_m3: 7800.0, friction: 0.3}
