# The paper's pregrasp demonstration: the tool alone in view, the hand 7 cm to the robot's right
# of the handle, then straight to the handle (thumb and fingers around it).
aspects:
  - {name: tool-in-view, appearance: tool, hand: park, epsilon_radius_m: 0.002, roa_radius_m: 0.0}
  - name: hand-beside-tool
    appearance: hand-beside
    hand: {position_m: [0.0, -0.07, 0.0]}
    epsilon_radius_m: 0.002
    roa_radius_m: 0.015
  - name: pregrasp
    appearance: pregrasp
    hand: {position_m: [0.0, 0.0, 0.0]}
    approach: straight
    waypoints: 10
    epsilon_radius_m: 0.002
    roa_radius_m: 0.005
edges:
  - {action: slide-to-beside, controller: relative-to-cloud-centre, error_bound_m: 0.015}
  - {action: slide-to-pregrasp, controller: relative-to-hand, error_bound_m: 0.003}
funnel: {action: servo, controller: visual_servo}
motor_resources: [right_arm]
