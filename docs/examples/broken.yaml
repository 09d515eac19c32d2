# A small mission with two mistakes, shown by the README (tests/unit/test_project.py runs it).
mission: broken
format: 1
field: {size: [150 ft, 150 ft], altitude: [30 ft, 60 ft], home: [-30 ft, -30 ft]}
targets: {rgv_a: {marker: 1}}
sensors: {primary: {resolution: [2304, 1296], fov: [102 deg, 67 deg]}}
initial: takeoff
final: [complete]
phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - {to: serach, when: drone.in_band}
  search:
    motion: {use: lawnmower, sensor: primary}
    transitions:
      - {to: complete, when: rgv_a.coarse_done, focus: rgv_a}
      - {to: search, when: rgv_a.in_view and drone.altitude > 30, focus: rgv_a}
  complete:
    motion: {use: return_home, altitude: 30 ft}
