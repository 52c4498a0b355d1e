# Paper §5.2.2 (Figure 12): changing behavior in real time by adding and composing behavior areas.
# SBs 1-5 and 8-10. At t1 = 3 s a permanent avoid area (the paper's BA_1: 0.2 m/s, 0.35 rad/s, Safety)
# is added on the robot, covering the right part of the lane ahead: the robot slows to its limits and
# turns anticlockwise toward the part of the lane without overlap. At t2 = 9 s a stop area (BA_2,
# NoDamage) is added on the robot for 4 s: it stands still, then squeezes past and reaches G1.
name: "5.2.2 injected behavior areas"
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_3, SB_4, SB_5, SB_8, SB_9, SB_10]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
events:
  - at: 3.0
    frame: robot
    add_behavior_area:
      id: BA_1
      EB_type: avoid
      EB_parameter_type: [translational speed limit, rotational speed limit]
      EB_parameter_value: [0.2 m/s, 0.35 rad/s]
      intention_type: Safety
      coordinates_x: [-0.5, 6.0, 6.0, -0.5]
      coordinates_y: [-1.6, -1.6, 0.25, 0.25]
      remove_at_every_loop: false
  - at: 9.0
    frame: robot
    duration: 4.0
    add_behavior_area:
      id: BA_2
      EB_type: stop
      EB_parameter_type: []
      EB_parameter_value: []
      intention_type: NoDamage
      coordinates_x: [-0.6, 0.6, 0.6, -0.6]
      coordinates_y: [-0.6, -0.6, 0.6, 0.6]
      remove_at_every_loop: false
duration: 120.0
dt: 0.1
laser: {range_max: 8.0}
expect: {goals_reached: [G1], no_collision: true, no_no_enter_entry: true}
