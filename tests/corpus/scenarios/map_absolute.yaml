# an absolute path as map
name: corpus base
map: /etc/passwd.geojson
behaviors: [support/behaviors.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [1.0, 1.25, 0.0], radius: 0.3, limits: [1.0, 1.5]}
goals: [G1]
duration: 30.0
dt: 0.1
