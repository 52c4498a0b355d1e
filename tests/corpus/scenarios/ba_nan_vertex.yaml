# an injected BA with a NaN vertex
name: corpus base
map: support/lab.geojson
behaviors: [support/behaviors.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [1.0, 1.25, 0.0], radius: 0.3, limits: [1.0, 1.5]}
goals: [G1]
duration: 30.0
dt: 0.1
events:
  - at: 2.0
    add_behavior_area:
      EB_type: avoid
      EB_parameter_type: [translational speed limit, rotational speed limit]
      EB_parameter_value: [0.2 m/s, 40 deg/s]
      intention_type: Safety
      coordinates_x: [4, 6, 6, 4]
      coordinates_y: [0, 0, .nan, 2]
