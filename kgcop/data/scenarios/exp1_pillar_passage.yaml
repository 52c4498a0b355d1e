# Paper §5.2.1 (Figure 11): changing behavior via the priority between intentions.
# SBs 1-5 and 8-10 of Table 1. The robot drives along lane L1 from S to goal G1 past the pillar at B
# (P_B, intruding 0.5 m into the lane). Run it as written (Progress above Safety: the avoid areas are
# dismissed, only the no-enter areas bind) and with
#   kgcop simulate exp1_pillar_passage.yaml --out DIR --priority NoDamage,CompleteTask,Safety,Progress
# (Safety above Progress: the robot slows down in the avoid areas and steers away from the pillar).
name: "5.2.1 pillar passage"
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_3, SB_4, SB_5, SB_8, SB_9, SB_10]
priority: [NoDamage, CompleteTask, Progress, Safety]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
duration: 60.0
dt: 0.1
laser: {range_max: 8.0}
expect: {goals_reached: [G1], no_collision: true, no_no_enter_entry: true}
