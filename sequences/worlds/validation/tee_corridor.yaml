# Validation world: a T -- an east-west corridor with a lab south of it and an archive north of it.
name: tee_corridor
description: Corridor with two side rooms; into the lab, back out into the corridor, then into the archive.
seed: 211
height_m: 2.7
min_clearance_m: 0.5
areas:
  - name: corridor
    box_m: [0.0, 4.0, 14.0, 6.3]
    wall: {texture: plaster, colour: [190, 186, 170]}
    floor: {texture: carpet, colour: [70, 80, 95]}
    ceiling: {texture: panels, colour: [220, 220, 214]}
    exposure: 0.9
    scatter: {pictures: 4, posters: 3, blobs: 6}
  - name: lab
    box_m: [3.0, -2.5, 9.5, 4.0]
    wall: {texture: concrete, colour: [200, 205, 210]}
    floor: {texture: tiles, colour: [185, 185, 175]}
    ceiling: {texture: ceiling, colour: [234, 234, 230]}
    exposure: 1.05
    scatter: {pictures: 3, posters: 2, blobs: 5, clocks: 1}
  - name: archive
    box_m: [7.5, 6.3, 13.0, 11.5]
    wall: {texture: wallpaper, colour: [215, 195, 160]}
    floor: {texture: wood, colour: [140, 100, 62]}
    ceiling: {texture: ceiling, colour: [226, 222, 212]}
    exposure: 0.85
    scatter: {pictures: 2, posters: 2, blobs: 3, clocks: 1}
doors:
  - {between: [corridor, lab], at_m: 6.0, width_m: 1.3, height_m: 2.1}
  - {between: [corridor, archive], at_m: 10.0, width_m: 1.2, height_m: 2.1}
decorations:
  - {kind: whiteboard, area: lab, wall: west, at_m: 0.5, z_m: 1.45, size_m: [1.6, 1.0]}
  - {kind: desk, area: lab, wall: south, at_m: 5.0, size_m: [1.8, 0.75, 0.78], colour: [180, 180, 185]}
  - {kind: cabinet, area: lab, wall: east, at_m: 1.5, size_m: [1.4, 0.5, 1.1], colour: [90, 110, 140]}
  - {kind: picture, area: lab, wall: east, at_m: -1.0, z_m: 1.5, size_m: [0.8, 0.6], image: immunohistochemistry}
  - {kind: shelf, area: lab, wall: south, at_m: 8.0, size_m: [1.4, 0.4, 1.9], colour: [150, 150, 155]}
  - {kind: picture, area: corridor, wall: north, at_m: 3.0, z_m: 1.5, size_m: [0.7, 0.5], image: hubble_deep_field}
  - {kind: poster, area: corridor, wall: south, at_m: 11.5, z_m: 1.5, size_m: [0.5, 0.7]}
  - {kind: clock, area: corridor, wall: east, at_m: 5.15, z_m: 2.3, size_m: [0.3, 0.3]}
  - {kind: shelf, area: archive, wall: north, at_m: 9.5, size_m: [2.0, 0.45, 2.2], colour: [110, 78, 50]}
  - {kind: shelf, area: archive, wall: north, at_m: 11.7, size_m: [1.8, 0.45, 2.2]}
  - {kind: shelf, area: archive, wall: east, at_m: 8.5, size_m: [1.6, 0.4, 2.0], colour: [120, 90, 60]}
  - {kind: picture, area: archive, wall: west, at_m: 9.0, z_m: 1.5, size_m: [0.9, 0.7], image: page}
  - {kind: window, area: archive, wall: west, at_m: 10.6, z_m: 1.6, size_m: [1.2, 1.0]}
trajectories:
  - name: lab_then_archive
    description: east along the corridor, into the lab and round it, back into the corridor, into the archive
    speed_mps: 0.7
    waypoints_m: [[1.0, 5.15], [4.5, 5.15], [5.6, 5.0], [6.0, 4.4], [6.0, 3.2], [6.2, 1.2], [7.6, 0.3], [8.2, 1.6], [6.8, 2.6], [6.0, 3.3], [6.0, 4.5], [6.5, 5.15], [8.2, 5.15], [9.6, 5.35], [10.0, 6.0], [10.0, 7.4], [10.6, 8.9], [11.5, 9.4]]
