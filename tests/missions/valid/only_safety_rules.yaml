# Safety rules that name the phases they leave with only: instead of except:, and a battery
# rule next to the geofence. No plugin is pinned to a distribution.
mission: only_rules
format: 1

field:
  size: [150 ft, 150 ft]
  altitude: [30 ft, 60 ft]
  home: [-30 ft, -30 ft]
  standoff: 30 ft

targets:
  rgv_a:
    marker: 1
  rgv_b:
    marker: 2

sensors:
  primary:
    resolution: [2304, 1296]
    fov: [102 deg, 67 deg]
    rate: 30 Hz

limits:
  mission_time: 10 min
  then: complete

safety:
  - name: boundary
    description: back to the field when outside it or its altitude band
    to: boundary
    when: not drone.in_bounds
    only: [search, trail, coarse]
  - name: battery
    description: home at once on a low battery, from anywhere but take-off
    to: complete
    when: drone.battery < 0.2
    only: [boundary, search, trail, coarse]

initial: takeoff
final: [complete]

phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - to: search
        when: drone.in_band

  boundary:
    motion: goto_center
    transitions:
      - to: search
        when: drone.in_bounds

  search:
    motion: {use: lawnmower, sensor: primary, altitude: 50 ft}
    transitions:
      - to: complete
        when: all_localized
      - to: trail
        when: next_target.in_view and not next_target.coarse_done
        focus: next_target

  trail:
    motion: {use: trail, altitude: 30 ft, lead: 1 s}
    transitions:
      - to: coarse
        when: held(focus.stopped, 3 s)
      - to: search
        when: focus.lost

  coarse:
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 40 ft, direction: cw}
    collect: {kind: coarse, sensor: primary}
    transitions:
      - to: search
        when: focus.coarse_done or focus.lost

  complete:
    motion: {use: return_home, altitude: 30 ft}
