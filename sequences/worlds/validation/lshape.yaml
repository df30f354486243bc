# Validation world: three rooms in an L; hall -> (east door) -> workshop -> (north door) -> small office.
name: lshape
description: Large hall, medium workshop east of it, small office north of the workshop (L shape).
seed: 101
height_m: 2.8
areas:
  - name: hall
    box_m: [0.0, 0.0, 10.0, 8.0]
    height_m: 3.0
    wall: {texture: concrete, colour: [205, 200, 190]}
    floor: {texture: tiles, colour: [170, 165, 150]}
    ceiling: {texture: panels, colour: [230, 230, 226]}
    exposure: 1.0
    scatter: {pictures: 5, posters: 4, blobs: 8, clocks: 1}
  - name: workshop
    box_m: [10.0, 0.0, 15.0, 5.0]
    wall: {texture: brick, colour: [160, 120, 100]}
    floor: {texture: wood, colour: [130, 95, 60]}
    ceiling: {texture: ceiling, colour: [220, 218, 210]}
    exposure: 0.9
    scatter: {pictures: 2, posters: 3, blobs: 5, clocks: 1}
  - name: office
    box_m: [11.0, 5.0, 14.5, 8.5]
    wall: {texture: wallpaper, colour: [200, 215, 225]}
    floor: {texture: carpet, colour: [80, 70, 100]}
    ceiling: {texture: ceiling, colour: [236, 236, 236]}
    exposure: 1.1
    scatter: {pictures: 2, posters: 1, blobs: 3}
doors:
  - {between: [hall, workshop], at_m: 2.5, width_m: 1.3}
  - {between: [workshop, office], at_m: 12.75, width_m: 1.3}
decorations:
  - {kind: shelf, area: hall, wall: north, at_m: 3.0, size_m: [2.0, 0.45, 2.2]}
  - {kind: cabinet, area: hall, wall: west, at_m: 5.5, size_m: [1.4, 0.5, 1.0], colour: [70, 100, 130]}
  - {kind: whiteboard, area: hall, wall: south, at_m: 5.0, z_m: 1.5, size_m: [1.8, 1.0]}
  - {kind: window, area: hall, wall: north, at_m: 7.5, z_m: 1.7, size_m: [2.0, 1.2]}
  - {kind: picture, area: hall, wall: west, at_m: 2.0, z_m: 1.5, size_m: [1.0, 0.8], image: rocket}
  - {kind: desk, area: workshop, wall: south, at_m: 13.0, size_m: [1.6, 0.7, 0.8], colour: [160, 160, 160]}
  - {kind: shelf, area: workshop, wall: east, at_m: 2.5, size_m: [1.6, 0.4, 1.9], colour: [120, 85, 55]}
  - {kind: picture, area: workshop, wall: north, at_m: 10.8, z_m: 1.5, size_m: [0.6, 0.5], image: coins}
  - {kind: cabinet, area: office, wall: north, at_m: 12.0, size_m: [1.0, 0.4, 1.0]}
  - {kind: picture, area: office, wall: west, at_m: 7.0, z_m: 1.5, size_m: [0.8, 0.6], image: camera}
  - {kind: poster, area: office, wall: east, at_m: 6.8, z_m: 1.5, size_m: [0.5, 0.7]}
trajectories:
  - name: hall_workshop_office
    description: across the large hall, east door into the workshop, north door into the small office
    speed_mps: 0.7
    waypoints_m: [[2.0, 2.0], [4.5, 5.5], [8.0, 4.5], [8.8, 2.5], [11.2, 2.5], [12.75, 3.2], [12.75, 6.0], [13.6, 7.3], [12.3, 7.2], [12.0, 6.2]]
