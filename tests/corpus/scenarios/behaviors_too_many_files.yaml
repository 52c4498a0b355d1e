# 65 different behaviors files (one more than the bound)
name: corpus base
map: support/lab.geojson
behaviors: [sb0.ttl, sb1.ttl, sb2.ttl, sb3.ttl, sb4.ttl, sb5.ttl, sb6.ttl, sb7.ttl, sb8.ttl, sb9.ttl, sb10.ttl, sb11.ttl, sb12.ttl, sb13.ttl, sb14.ttl, sb15.ttl, sb16.ttl, sb17.ttl, sb18.ttl, sb19.ttl, sb20.ttl, sb21.ttl, sb22.ttl, sb23.ttl, sb24.ttl, sb25.ttl, sb26.ttl, sb27.ttl, sb28.ttl, sb29.ttl, sb30.ttl, sb31.ttl, sb32.ttl, sb33.ttl, sb34.ttl, sb35.ttl, sb36.ttl, sb37.ttl, sb38.ttl, sb39.ttl, sb40.ttl, sb41.ttl, sb42.ttl, sb43.ttl, sb44.ttl, sb45.ttl, sb46.ttl, sb47.ttl, sb48.ttl, sb49.ttl, sb50.ttl, sb51.ttl, sb52.ttl, sb53.ttl, sb54.ttl, sb55.ttl, sb56.ttl, sb57.ttl, sb58.ttl, sb59.ttl, sb60.ttl, sb61.ttl, sb62.ttl, sb63.ttl, sb64.ttl]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [1.0, 1.25, 0.0], radius: 0.3, limits: [1.0, 1.5]}
goals: [G1]
duration: 30.0
dt: 0.1
