# A hex-handled driver whose handle is a mesh (handle.stl: a binary STL hexagonal prism, 24
# triangles, circumradius 17.5 mm, z 35-135 mm, metres in the object frame): a red
# plastic handle, its mass shared by volume with the steel peg's.
name: hex-driver
description: Driver with a red hexagonal handle (an STL mesh), standing in the tool stand.
rests_on: stand
stand_peg: peg
mass_kg: 0.12
friction: 0.6
grasp_site_m: [0.0, 0.0, 0.085]
textures:
  handle: {pattern: blobs, seed: 201, base_rgb: [200, 60, 50], specular: 0.1}
  steel: {pattern: blobs, seed: 202, base_rgb: [170, 175, 190], specular: 0.3}
parts:
  - {name: shaft, type: cylinder, fromto_m: [0, 0, -0.005, 0, 0, 0.035], size_m: [0.004],
     texture: steel, collides: false}
  - {name: handle, type: mesh, mesh: handle.stl, texture: handle}
  - {name: peg, type: box, pos_m: [0, 0, 0.01], size_m: [0.0045, 0.0045, 0.025], visible: false,
     density_kg_m3: 7800.0, friction: 0.3}
