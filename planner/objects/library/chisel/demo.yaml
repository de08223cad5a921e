# The screwdriver's pregrasp demonstration, on this tool's handle.
aspects:
  - {name: tool-in-view, hand: park, epsilon_radius_m: 0.002, roa_radius_m: 0.0}
  - {name: hand-beside-tool, hand: {position_m: [0.0, -0.07, 0.0]}, epsilon_radius_m: 0.002,
     roa_radius_m: 0.015}
  - {name: pregrasp, hand: {position_m: [0.0, 0.0, 0.0]}, approach: straight, waypoints: 10,
     epsilon_radius_m: 0.002, roa_radius_m: 0.005}
edges:
  - {action: slide-to-beside, controller: relative_to_cloud_centre, error_bound_m: 0.015}
  - {action: slide-to-pregrasp, controller: relative_to_hand, error_bound_m: 0.003}
# Information gathering: the parked view from four other head viewpoints. Turned left, right or
# down the head shows the same few millimetres of steel (a rotation about the neck: likelihood
# ratios 0.9-1.6 between the screwdriver, the awl and the chisel:
# docs/decisions/0031-honest-labels-and-the-zoom.md), so those views
# share the stand tools' labels. The last is a 20x zoom at the steel between the stand's post
# and the handle, which resolves the tip: it carries the tool's own label.
views:
  - {name: tool-from-left, appearance: tool-from-left, action: look-left,
     head: {pan_rad: 0.15, tilt_rad: 0.0}}
  - {name: tool-from-right, appearance: tool-from-right, action: look-right,
     head: {pan_rad: -0.15, tilt_rad: 0.0}}
  - {name: tool-from-above, appearance: tool-from-above, action: look-down,
     head: {pan_rad: 0.0, tilt_rad: 0.12}}
  - {name: tool-zoomed, appearance: chisel-zoomed, action: look-zoom,
     head: {pan_rad: 0.073, tilt_rad: 0.011, zoom: 20.0}}
home_view_action: look-ahead
