# Paper §5.2.4 (Figure 14): dealing with dynamic or unknown objects.
# All SBs of Table 1. The robot has passed G2 and drives along lane L7 toward G6. A person walks toward
# it on the lane (SB11 comfort zone, SB12 no-enter area, HumanInDirection toward the robot) and stops
# beside a trash bin that is not on the semantic map: the laser points of the bin are not inside any
# known no-enter area, so they become unclassified laser points and, by SB13, a no-enter area. While
# the person and the bin block the lane the robot stops; once the person has left it passes the bin.
name: "5.2.4 human and unknown bin"
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [19.0, 2.25, 3.14159265], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G6]
humans:
  - id: walker
    path: [[8.0, 2.7], [12.6, 2.7], [12.6, 9.0]]
    waits: [0.0, 14.0, 0.0]
    speed: 0.8
    start: 0.0
obstacles:
  - id: trash_bin
    polygon: [[12.2, 0.9], [12.8, 0.9], [12.8, 1.6], [12.2, 1.6]]
duration: 120.0
dt: 0.1
laser: {range_max: 8.0}
expect: {goals_reached: [G6], no_collision: true, no_no_enter_entry: true}
