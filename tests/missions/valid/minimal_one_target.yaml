# The smallest useful mission: one target, three phases, and only the required keys (no
# planner, collection, limits or safety sections: their defaults apply, and the time limit
# leads to the phase named complete).
mission: minimal
format: 1

field:
  size: [100 ft, 80 ft]
  altitude: [30 ft, 60 ft]
  home: [-40 ft, -40 ft]

targets:
  rgv:
    marker: 7

sensors:
  camera:
    resolution: [1920, 1080]
    fov: [90 deg, 60 deg]

initial: takeoff
final: [complete]

phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - to: search
        when: drone.in_band

  search:
    motion: {use: lawnmower, sensor: camera}
    transitions:
      - to: complete
        when: rgv.seen

  complete:
    motion: {use: return_home, altitude: 30 ft}
