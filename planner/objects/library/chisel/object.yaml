# A look-alike of the screwdriver: the same yellow handle with a flat, wide chisel blade.
name: chisel
description: Wood chisel standing in the tool stand, handle up; the screwdriver's handle, a blade.
rests_on: stand
stand_peg: peg
mass_kg: 0.14
friction: 0.6
grasp_site_m: [0.0, 0.0, 0.085]
textures:
  handle: {pattern: blobs, seed: 106, base_rgb: [230, 190, 40], specular: 0.1}
  steel: {pattern: blobs, seed: 107, base_rgb: [190, 190, 200], specular: 0.3}
parts:
  - {name: blade, type: box, pos_m: [0, 0, 0.015], size_m: [0.0012, 0.008, 0.02],
     texture: steel, collides: false}
  - {name: handle, type: cylinder, fromto_m: [0, 0, 0.035, 0, 0, 0.135], size_m: [0.016],
     texture: handle, density_kg_m3: 1100.0}
  - {name: handle_cap, type: sphere, pos_m: [0, 0, 0.135], size_m: [0.016], texture: handle,
     density_kg_m3: 1100.0}
  - {name: peg, type: box, pos_m: [0, 0, 0.01], size_m: [0.0045, 0.0045, 0.025], visible: false,
     density_kg_m3: 7800.0, friction: 0.3}
