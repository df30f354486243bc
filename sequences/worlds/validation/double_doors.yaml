# Validation world: three rooms in a row joined by double doors (1.8 m and 1.7 m openings).
name: double_doors
description: Lobby, hall and ward in a row, joined by double doors 1.8 m and 1.7 m wide.
seed: 911
height_m: 2.8
min_clearance_m: 0.4
areas:
  - name: lobby
    box_m: [0.0, 0.0, 6.0, 5.0]
    wall: {texture: plaster, colour: [205, 195, 175]}
    floor: {texture: tiles, colour: [160, 150, 140]}
    ceiling: {texture: ceiling, colour: [234, 232, 228]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 2, blobs: 4, clocks: 1}
  - name: hall
    box_m: [6.0, -1.0, 13.0, 6.0]
    wall: {texture: concrete, colour: [185, 190, 198]}
    floor: {texture: wood, colour: [140, 100, 70]}
    ceiling: {texture: panels, colour: [224, 224, 220]}
    exposure: 0.9
    scatter: {pictures: 3, posters: 3, blobs: 5}
  - name: ward
    box_m: [13.0, 0.0, 18.5, 5.0]
    wall: {texture: wallpaper, colour: [200, 215, 200]}
    floor: {texture: carpet, colour: [90, 100, 120]}
    ceiling: {texture: ceiling, colour: [236, 236, 232]}
    exposure: 1.1
    scatter: {pictures: 3, posters: 1, blobs: 4, clocks: 1}
doors:
  - {between: [lobby, hall], at_m: 2.5, width_m: 1.8, height_m: 2.2}
  - {between: [hall, ward], at_m: 2.5, width_m: 1.7, height_m: 2.2}
decorations:
  - {kind: desk, area: lobby, wall: north, at_m: 2.0, size_m: [1.8, 0.8, 0.75], colour: [150, 110, 80]}
  - {kind: shelf, area: lobby, wall: south, at_m: 3.5, size_m: [1.6, 0.4, 2.0]}
  - {kind: picture, area: lobby, wall: west, at_m: 2.5, z_m: 1.5, size_m: [0.9, 0.7], image: astronaut}
  - {kind: cabinet, area: hall, wall: north, at_m: 8.0, size_m: [1.8, 0.6, 1.0], colour: [70, 90, 120]}
  - {kind: whiteboard, area: hall, wall: south, at_m: 9.5, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: shelf, area: hall, wall: north, at_m: 11.0, size_m: [1.4, 0.4, 1.9], colour: [160, 160, 160]}
  - {kind: window, area: ward, wall: north, at_m: 15.5, z_m: 1.6, size_m: [1.6, 1.0]}
  - {kind: cabinet, area: ward, wall: south, at_m: 16.5, size_m: [1.4, 0.6, 0.9], colour: [200, 60, 50]}
  - {kind: picture, area: ward, wall: east, at_m: 2.5, z_m: 1.5, size_m: [0.8, 0.6], image: coffee}
trajectories:
  - name: through
    description: west to east through the lobby, the hall and the ward
    speed_mps: 0.7
    waypoints_m: [[1.0, 2.0], [3.0, 3.0], [5.0, 2.5], [7.5, 2.5], [9.5, 3.6], [11.5, 2.5], [14.5, 2.5], [16.5, 3.0], [17.6, 2.0]]
