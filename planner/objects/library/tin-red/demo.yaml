# The tin's pregrasp: the tin alone in view, the hand 7 cm to the robot's right of the tin and
# 3 cm below its middle (6 cm above the table, the palm 1.8 cm clear of it), then straight in,
# thumb and fingers either side of the tin. Low on the tin, the hand leaves the tin's upper part in
# the head camera's view, a larger object reference for the relative residual of the pregrasp's
# funnel. The aspect names are the library's shared ones (every model a candidate of one trial,
# one start and goal); the appearance labels are the tin's own.
aspects:
  - {name: tool-in-view, appearance: tin-in-view, hand: park, epsilon_radius_m: 0.002,
     roa_radius_m: 0.0}
  - {name: hand-beside-tool, appearance: hand-beside-tin, hand: {position_m: [0.0, -0.07, -0.03]},
     epsilon_radius_m: 0.002, roa_radius_m: 0.015}
  - {name: pregrasp, hand: {position_m: [0.0, 0.0, -0.03]}, approach: straight, waypoints: 10,
     epsilon_radius_m: 0.002, roa_radius_m: 0.005}
edges:
  - {action: slide-to-beside, controller: relative_to_cloud_centre, error_bound_m: 0.015}
  - {action: slide-to-pregrasp, controller: relative_to_hand, error_bound_m: 0.003}
# Information gathering: the parked view from four other head viewpoints (the last the stand
# tools' 20x zoom, on the tin's front face). Their appearance
# labels are the tins' shared ones, as is push-aside's: no head pose sees the labelled face and
# push-aside leaves it unseen (likelihood ratio 1.00:
# docs/decisions/0031-honest-labels-and-the-zoom.md); only the topple's label
# is the tin's own.
views:
  - {name: tool-from-left, appearance: tin-from-left, action: look-left,
     head: {pan_rad: 0.15, tilt_rad: 0.0}}
  - {name: tool-from-right, appearance: tin-from-right, action: look-right,
     head: {pan_rad: -0.15, tilt_rad: 0.0}}
  - {name: tool-from-above, appearance: tin-from-above, action: look-down,
     head: {pan_rad: 0.0, tilt_rad: 0.12}}
  - {name: tool-zoomed, appearance: tin-zoomed, action: look-zoom,
     head: {pan_rad: 0.073, tilt_rad: 0.011, zoom: 20.0}}
home_view_action: look-ahead
# A manual action through contacts: push the tin 9 cm to the robot's left, 4 cm above the table.
manual:
  - {name: tool-pushed, appearance: tin-pushed, action: push-aside, controller: push,
     approach_m: [0.0, -0.07, 0.0], start_m: [0.0, -0.05, -0.08], push_m: [0.0, 0.09, 0.0],
     waypoints: 10}
# A topple through contacts: the hand comes from the tin's right 2 cm below its top and pushes
# 6 cm to the robot's left, so the tin falls onto its left face with the labelled face up.
# Then the lying tin's pregrasp (positions in the tin's own frame, which the topple turned: its
# z axis now points to the robot's left, its -y axis up). The hand goes 7 cm to the right of the
# tin's end and 2.8 cm above the pregrasp (the fingers clear of the tin's top), then in and down
# around it: the end between thumb and fingers, the palm 1.85 cm from the end face as at the
# standing pregrasp, the grasp centre 5.2 cm above the table (the palm's lower edge 1 cm above
# it; lower, the arm reaches the tin's end only with its elbow straight).
  - {name: tool-toppled, appearance: tin-red-toppled, action: topple, controller: topple,
     approach_m: [0.0, -0.07, -0.02], start_m: [0.0, -0.05, -0.02], push_m: [0.0, 0.06, 0.0],
     waypoints: 10,
     then: [
       {name: hand-beside-toppled, appearance: hand-beside-lying-tin,
        position_m: [0.0, -0.066, -0.056], action: slide-beside-toppled,
        controller: relative_to_cloud_centre, roa_radius_m: 0.015},
       {name: pregrasp-toppled, appearance: pregrasp-tin-toppled,
        position_m: [0.0, -0.038, 0.014], action: slide-to-pregrasp-toppled,
        controller: relative_to_hand, roa_radius_m: 0.005, error_bound_m: 0.003}]}
