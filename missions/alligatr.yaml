# yaml-language-server: $schema=../alligatr/mission/mission.schema.json
#
# ALLIGATR: Autonomous Localization for GPS-denied Aerial Tracking and Reconnaissance.
#
# A quadcopter takes off from a pad beside a 150 ft x 150 ft field, searches the field for two
# ground vehicles (RGV-A, then RGV-B), trails each one until it stops, orbits it to gather 60 s
# of coarse localization data, circles closely over it, facing it, for 30 s of fine data, then
# holds both in view for 20 s of joint data and flies back to the pad for a manual landing. An
# operator can take over at any moment by switching the autopilot out of GUIDED.
#
# How to read this file:
#   - Quantities carry units: 150 ft, 60 s, 2 m/s, 70 deg, 30 Hz. alligatr converts them once.
#   - Positions are in the field frame: x east, y north, from the field's south-west corner.
#   - Each phase flies one motion primitive and lists its transitions in order. A transition's
#     `when:` is a guard: a condition on the signals in docs/guards.md. The planner proposes the
#     first transition whose guard is true, and takes it once it wins 3 of the last 5 ticks.
#   - Safety rules (below) are checked before a phase's own transitions and are never delayed.
#   - `alligatr-fsm validate missions/alligatr.yaml` checks everything in this file.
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

# The altitude the autopilot flies by is off by this much (one sigma; the seed's figure for
# the Here2 GPS). The true altitude is the flown one minus that error, so every phase flies
# at least this far inside the band: validate warns (W504) where one does not.
navigation:
  altitude_sigma: 8.2 ft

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

# How the tracker makes targets of observations and decides what the guards read of them
# (docs/guards.md). Every key is optional; these are the defaults.
tracking:
  lost_after: 3 s             # unseen this long: lost
  stopped_below: 0.2 m/s      # slower than this for the hysteresis: stopped ...
  moving_above: 0.5 m/s       # ... faster than this for the hysteresis: moving
  hysteresis: 1 s             # so a pause at a turn is not a stop
  speed_window: 4 s           # the speed is fitted over this long
  confirm: {hits: 6, within: 1 s}   # a blob seen in 6 frames within 1 s becomes a target
  gate: 13.8                  # squared Mahalanobis distance of a blob to its target (99.9 %)
  prediction_sigma: 0.5 m     # added to every prediction: a vehicle's size, a turn
  max_target_speed: 3 m/s     # how fast a vehicle may have driven while unseen
  ignore_radius: 2 m          # blobs this close to a localized target are ignored (AUT 5.2)
  marker_memory: 1 s          # with identified_takes_blobs: a marker read this recently wins
  identified_takes_blobs: false   # a target identified by its marker takes no blobs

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
    motion: {use: climb, altitude: 45 ft}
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
    motion: {use: lawnmower, sensor: primary, altitude: 45 ft, overlap: 0.2}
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
    motion: {use: trail, altitude: 45 ft}
    transitions:
      # Stopped means a speed of about 0 held for 3 s, so a pause at a turn does not count.
      - to: coarse
        when: held(focus.speed < 0.2 m/s, 3 s)
      - to: search
        when: focus.lost

  coarse:
    description: orbit the focus target, gathering coarse data with the primary camera (AUT 7)
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 45 ft}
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
    description: >-
      circle tightly over the focus target, nose on it, gathering fine data with the secondary
      camera (AUT 8.1: an informative manoeuvre, not a hover)
    # Facing the target on a small circle turns the drone all the way round it, so a camera
    # mount or attitude error that lasts the flight, fixed to the drone, pushes the estimate
    # a different way from each side and cancels; a hover keeps all of it (docs/errors.md).
    # 8 ft from 45 ft is 10 deg off nadir, along the image's wide axis (as the nose): inside
    # the secondary camera's 33 deg half-width even as the copter tips by up to 17 deg to turn
    # onto each tick's new point of the circle.
    motion: {use: orbit, radius: 8 ft, speed: 1 m/s, altitude: 45 ft}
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
    motion: {use: return_home, altitude: 45 ft}
