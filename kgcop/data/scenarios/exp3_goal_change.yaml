# Paper §5.2.3 (Figure 13): reconfiguring the behavior map by changing the semantic map.
# All SBs of Table 1. The destination is G1; once the robot has stopped in G1 the destination becomes
# G2 (an annotation change of non-displaceable SAs: the behavior map regenerates by itself). The drive
# area moves from lane L1 to lane L2 (the lane that contains G2 and intersects the robot), its direction
# points down toward G2, and new avoid areas appear where the bottom wall intersects L2.
name: "5.2.3 goal change"
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [14.0, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1, G2]
duration: 90.0
dt: 0.1
laser: {range_max: 8.0}
expect: {goals_reached: [G1, G2], no_collision: true, no_no_enter_entry: true}
