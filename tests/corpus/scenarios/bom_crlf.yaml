# BOM and CRLF; the unknown key is on line 6
name: corpus base
map: support/lab.geojson
behaviors: [support/behaviors.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robto: {start: [1.0, 1.25, 0.0], radius: 0.3, limits: [1.0, 1.5]}
goals: [G1]
duration: 30.0
dt: 0.1
