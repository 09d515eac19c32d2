# Guards written in every YAML scalar style: plain, single- and double-quoted, plain over
# several lines, folded (>-) and literal (|), with flow-style transitions in between.
mission: guard_styles
format: 1

field:
  size: [150 ft, 150 ft]
  altitude: [30 ft, 60 ft]
  home: [-30 ft, -30 ft]

targets:
  rgv_a: {marker: 1}
  rgv_b: {marker: 2}

sensors:
  primary:
    resolution: [2304, 1296]
    fov: [102 deg, 67 deg]

collection:
  coarse: 1 min
  fine: 30 s
  joint: 20 s

limits:
  mission_time: 8 min
  then: complete

safety:
  - name: boundary
    to: boundary
    when: "not drone.in_bounds"
    except: [takeoff, boundary]

initial: takeoff
final: [complete]

phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - {to: search, when: 'drone.in_band'}

  boundary:
    motion: {use: goto_center}
    transitions:
      - to: search
        when: "drone.in_bounds"

  search:
    motion: {use: lawnmower, sensor: primary}
    transitions:
      - to: joint
        when: all_localized
      - to: trail
        when: 'next_target.in_view and not next_target.coarse_done'
        focus: next_target
      - to: fine
        when: next_target.coarse_done
          and not next_target.fine_done
        focus: next_target

  trail:
    motion: {use: trail, altitude: 30 ft}
    transitions:
      - to: coarse
        when: |
          held(focus.speed < 0.2 m/s,
               3 s)
      - to: search
        when: >-
          focus.lost

  coarse:
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 40 ft}
    collect: {kind: coarse, target: focus, sensor: primary}
    transitions:
      - to: fine
        when: >-
          focus.coarse_time >= collection.coarse
      - to: search
        when: "focus.lost
          and focus.coarse_time < collection.coarse"

  fine:
    motion: {use: hold, altitude: 30 ft}
    collect: {kind: fine, target: focus, sensor: primary}
    transitions:
      - {to: joint, when: "focus.fine_done and all_localized"}
      - {to: search, when: 'focus.fine_done and not all_localized'}
      - to: search
        when: |-
          focus.lost
          and not focus.fine_done

  joint:
    motion: {use: joint, sensor: primary, margin: 3 m}
    collect: {kind: joint, target: all, sensor: primary}
    transitions:
      - to: complete
        when: joint_done

  complete:
    motion: {use: return_home, altitude: 30 ft}
