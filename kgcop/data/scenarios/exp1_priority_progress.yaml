# Paper §5.2.1 (Figure 11): the pillar passage with Progress above Safety.
# SBs 1-5 and 8-10 of Table 1. The robot drives along lane L1 from S to goal G1 past the pillar at B.
name: "§5.2.1 pillar passage, Progress > Safety"
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
behavior_subset: [SB1, SB2, SB3, SB4, SB5, SB8, SB9, SB10]
priority: [NoDamage, CompleteTask, Progress, Safety]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
duration: 40.0
dt: 0.1
