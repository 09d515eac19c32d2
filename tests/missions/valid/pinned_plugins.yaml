# Plugins pinned to the distribution that offers them (distribution:name), written both as
# a bare name and as a mapping with use:.
mission: pinned
format: 1

field:
  size: [120 ft, 200 ft]
  altitude: [25 ft, 80 ft]
  home: [60 ft, -40 ft]
  standoff: 30 ft

targets:
  rgv:
    marker: 3
    description: the only ground vehicle

sensors:
  primary:
    resolution: [2304, 1296]
    fov: [102 deg, 67 deg]

initial: takeoff
final: [complete]

limits:
  mission_time: 6 min

phases:
  takeoff:
    motion: {use: "alligatr:climb", altitude: 25 ft}
    transitions:
      - to: search
        when: drone.in_band

  search:
    motion: {use: "alligatr:lawnmower", sensor: primary, altitude: 80 ft}
    transitions:
      - to: trail
        when: rgv.in_view and not rgv.coarse_done
        focus: rgv
      - to: complete
        when: rgv.coarse_done

  trail:
    motion: "alligatr:trail"
    transitions:
      - to: coarse
        when: held(rgv.stopped, 2 s)
      - to: search
        when: rgv.lost

  coarse:
    motion: {use: "alligatr:orbit", radius: 20 ft, speed: 3 ft/s, altitude: 40 ft}
    collect: {kind: coarse, target: rgv, sensor: primary}
    transitions:
      - to: complete
        when: rgv.coarse_done
      - to: search
        when: rgv.lost and not rgv.coarse_done

  complete:
    motion: {use: "alligatr:return_home", altitude: 30 ft}
