# The screwdriver's pregrasp demonstration, on this tool's handle.
aspects:
  - {name: tool-in-view, hand: park, epsilon_radius_m: 0.002, roa_radius_m: 0.0}
  - {name: hand-beside-tool, hand: {position_m: [0.0, -0.07, 0.0]}, epsilon_radius_m: 0.002,
     roa_radius_m: 0.015}
  - {name: pregrasp, hand: {position_m: [0.0, 0.0, 0.0]}, approach: straight, waypoints: 10,
     epsilon_radius_m: 0.002, roa_radius_m: 0.005}
edges:
  - {action: slide-to-beside, controller: relative-to-cloud-centre, error_bound_m: 0.015}
  - {action: slide-to-pregrasp, controller: relative-to-hand, error_bound_m: 0.003}
