# expect: E600 40:18
# A calibration that names a directory, not a file.
mission: alligatr
format: 1
description: >-
  Find, trail and localize two ground vehicles (coarse, fine, joint) in a 150 ft x 150 ft
  field, then return to the launch pad.

field:
  size: [150 ft, 150 ft]      # east-west, north-south
  altitude: [30 ft, 60 ft]    # autonomous flight stays in this band (AUT 1.2)
  home: [-30 ft, -30 ft]      # the launch pad, south-west of the field (FR 3)
  standoff: 30 ft             # the pad is at least this far from the field

# The ground vehicles, in the order they are pursued. Each carries an ArUco marker so the
# drone can tell them apart (SNS 4).
targets:
  rgv_a:
    marker: 1
    description: the first ground vehicle to localize
  rgv_b:
    marker: 2
    description: the second ground vehicle

# Both cameras are IMX708 modules pointing straight down, in the binned 2304 x 1296 mode.
sensors:
  primary:
    description: IMX708 wide (Camera Module 3 Wide); search, coarse and joint data (SNS 2.1)
    resolution: [2304, 1296]
    fov: [102 deg, 67 deg]
    rate: 30 Hz
    # Both run on every frame. Where a vehicle's 30 cm marker is resolvable (up to about 60 ft
    # on this camera) aruco gives its identity and its scale; blob finds the vehicles where it
    # is not, and a blob on a marker already found is the same vehicle, so it is dropped.
    detector: [{use: aruco, dictionary: DICT_4X4_50}, blob]
  secondary:
    description: IMX708 standard (Camera Module 3); fine data (SNS 3.1)
    resolution: [2304, 1296]
    fov: [66 deg, 41 deg]
    calibration: ../cameras
    rate: 30 Hz
    detector: {use: aruco, dictionary: DICT_4X4_50}   # reads each vehicle's marker id

# Each detection goes to the first localizer that accepts it. aruco_scale takes the markers:
# their known size, not the altimeter, sets the scale, so an altimeter bias does not displace
# a vehicle seen off-nadir (8 ft of bias moves a point 5 m off-nadir by 1.3 m from 31 ft).
# marker_size is the printed marker's side, black border included: measure yours. pinhole
# places everything else (blobs) by the exact ray and ground intersection with the altimeter.
localizer:
  - {use: aruco_scale, marker_size: 30 cm}
  - pinhole

planner:
  rate: 2 Hz                  # the mission planner runs every 0.5 s
  vote: {window: 5, majority: 3}   # the phase smoother: 3 of the last 5 proposals must agree
  estimate_window: 15         # the computer-vision smoother: 15 frames per estimate

# How much data of each kind localizes a target (AUT 4.4 to 4.6).
collection:
  coarse: 60 s
  fine: 30 s
  joint: 20 s

limits:
  mission_time: 8 min         # then the mission ends, whatever phase it is in
  then: complete

# On a copter flown over MAVLink the operator can take over at any moment with the mode switch,
# or command the mission from the ground station or the terminal (AUT 11): start, hover,
# resume, abort, manual (docs/flying.md).
operator:
  abort: RTL                  # abort: the autopilot flies back to the pad and lands (AUT 11.3)
  manual: LOITER              # manual: the pilot's transmitter flies it, holding position (AUT 11.4)
  on_crash: LOITER            # a run that fails or is killed leaves the copter hovering in LOITER

safety:
  # Every phase but takeoff, boundary and complete (final phases are never left) returns to the
  # field at once when the drone is outside the field or its altitude band (AUT 1).
  - name: boundary
    to: boundary
    when: not drone.in_bounds
    except: [takeoff, boundary]

initial: takeoff
final: [complete]

phases:
  takeoff:
    description: climb from the pad to the bottom of the altitude band (AUT 4.1)
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - to: search
        when: drone.in_band

  boundary:
    description: fly back to the centre of the field
    motion: {use: goto_center, altitude: 45 ft}
    transitions:
      - to: search
        when: drone.in_bounds

  search:
    description: >-
      fly a lawnmower pattern over the field; targets in view are considered in the declared
      order, and a localized target is ignored so it is never re-acquired (AUT 5.2)
    motion: {use: lawnmower, sensor: primary, altitude: 50 ft, overlap: 0.2}
    transitions:
      # next_target is the first target, in declared order, that is in view and not yet
      # localized; when there is none, guards that read it are unknown and do not fire.
      - to: joint
        when: all_localized
      - to: fine
        when: next_target.coarse_done
        focus: next_target
      - to: trail
        when: next_target.in_view and not next_target.coarse_done
        focus: next_target

  trail:
    description: follow the focus target until it stops (AUT 4.2, AUT 6)
    motion: {use: trail, altitude: 30 ft}
    transitions:
      # Stopped means a speed of about 0 held for 3 s, so a pause at a turn does not count.
      - to: coarse
        when: held(focus.speed < 0.2 m/s, 3 s)
      - to: search
        when: focus.lost

  coarse:
    description: orbit the focus target, gathering coarse data with the primary camera (AUT 7)
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 40 ft}
    collect: {kind: coarse, target: focus, sensor: primary}
    transitions:
      - to: fine
        when: focus.coarse_done
      # If the target moves off, follow it; the coarse data gathered so far is kept.
      - to: trail
        when: focus.moving and not focus.coarse_done
      - to: search
        when: focus.lost and not focus.coarse_done

  fine:
    description: hover over the focus target, gathering fine data with the secondary camera (AUT 8)
    motion: {use: hold, altitude: 30 ft}
    collect: {kind: fine, target: focus, sensor: secondary}
    transitions:
      - to: joint
        when: focus.fine_done and all_localized
      - to: search               # on to the next target
        when: focus.fine_done and not all_localized
      - to: trail
        when: focus.moving and not focus.fine_done
      - to: search
        when: focus.lost and not focus.fine_done

  joint:
    description: >-
      climb over the midpoint of both targets, turn until both are in view, then descend to the
      lowest altitude that keeps both in view, gathering joint data (AUT 9)
    motion: {use: joint, sensor: primary, margin: 3 m}
    collect: {kind: joint, target: all, sensor: primary}
    transitions:
      - to: complete
        when: joint_done

  complete:
    description: fly back over the launch pad and hold there for a manual landing (AUT 3)
    motion: {use: return_home, altitude: 30 ft}
