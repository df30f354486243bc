# Validation world: one large hall with two shallow alcoves; a lap round it -- no area change.
name: big_hall_alcoves
description: A 12 x 8 m exhibition hall with furniture and two shallow alcoves; one lap round the hall.
seed: 1709
height_m: 3.2
areas:
  - name: hall
    box_m: [0.0, 0.0, 12.0, 8.0]
    wall: {texture: plaster, colour: [222, 214, 198]}
    floor: {texture: wood, colour: [150, 112, 74]}
    ceiling: {texture: panels, colour: [230, 230, 226]}
    exposure: 1.0
    scatter: {pictures: 6, posters: 4, blobs: 8, clocks: 1}
  - name: north_alcove
    box_m: [3.0, 8.0, 5.5, 9.6]
    height_m: 2.7
    wall: {texture: plaster, colour: [222, 214, 198]}
    floor: {texture: wood, colour: [150, 112, 74]}
    ceiling: {texture: panels, colour: [230, 230, 226]}
    exposure: 1.0
    scatter: {pictures: 1}
  - name: east_alcove
    box_m: [12.0, 2.0, 13.6, 5.0]
    height_m: 2.7
    wall: {texture: plaster, colour: [222, 214, 198]}
    floor: {texture: wood, colour: [150, 112, 74]}
    ceiling: {texture: panels, colour: [230, 230, 226]}
    exposure: 1.0
    scatter: {posters: 1}
doors:
  - {between: [hall, north_alcove], at_m: 4.25, width_m: 2.5, height_m: 2.5}
  - {between: [hall, east_alcove], at_m: 3.5, width_m: 3.0, height_m: 2.5}
decorations:
  - {kind: shelf, area: hall, wall: south, at_m: 2.5, size_m: [2.0, 0.45, 2.2], colour: [110, 80, 55]}
  - {kind: cabinet, area: hall, wall: south, at_m: 7.0, size_m: [1.6, 0.5, 1.0], colour: [70, 100, 130]}
  - {kind: desk, area: hall, wall: west, at_m: 5.5, size_m: [1.6, 0.8, 0.75]}
  - {kind: shelf, area: hall, wall: north, at_m: 8.5, size_m: [1.8, 0.4, 2.0]}
  - {kind: window, area: hall, wall: north, at_m: 10.8, z_m: 1.8, size_m: [1.6, 1.2]}
  - {kind: whiteboard, area: hall, wall: east, at_m: 6.5, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: picture, area: hall, wall: west, at_m: 2.0, z_m: 1.6, size_m: [1.2, 0.9], image: hubble_deep_field}
  - {kind: picture, area: hall, wall: south, at_m: 10.5, z_m: 1.6, size_m: [1.0, 0.75], image: astronaut}
  - {kind: cabinet, area: north_alcove, wall: north, at_m: 4.25, size_m: [1.6, 0.5, 1.2], colour: [160, 60, 50]}
  - {kind: shelf, area: east_alcove, wall: east, at_m: 3.5, size_m: [2.0, 0.4, 2.0], colour: [120, 90, 60]}
trajectories:
  - name: lap
    description: one lap round the hall, past both alcoves, back to the start
    speed_mps: 0.7
    waypoints_m: [[2.0, 2.0], [6.0, 1.9], [10.0, 2.1], [10.3, 4.0], [10.0, 6.2], [6.5, 6.4], [4.25, 6.6], [2.2, 6.0], [2.0, 3.5], [2.6, 2.0]]
