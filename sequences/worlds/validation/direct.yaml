# Validation world: two rooms of different size joined directly by a door (no corridor).
name: direct
description: Bedroom and living room sharing one wall with a door in it.
seed: 202
height_m: 2.6
areas:
  - name: bedroom
    box_m: [0.0, 0.0, 5.0, 4.5]
    wall: {texture: wallpaper, colour: [225, 200, 190]}
    floor: {texture: carpet, colour: [120, 100, 90]}
    ceiling: {texture: ceiling, colour: [238, 236, 232]}
    exposure: 1.05
    scatter: {pictures: 3, posters: 2, blobs: 4, clocks: 1}
  - name: living
    box_m: [5.0, -1.0, 12.0, 6.0]
    wall: {texture: plaster, colour: [190, 200, 170]}
    floor: {texture: wood, colour: [150, 110, 70]}
    ceiling: {texture: panels, colour: [226, 226, 222]}
    exposure: 0.9
    scatter: {pictures: 4, posters: 2, blobs: 6, clocks: 1}
doors:
  - {between: [bedroom, living], at_m: 2.0, width_m: 1.3, height_m: 2.05}
decorations:
  - {kind: cabinet, area: bedroom, wall: north, at_m: 1.5, size_m: [1.4, 0.55, 1.1], colour: [200, 180, 150]}
  - {kind: picture, area: bedroom, wall: west, at_m: 2.5, z_m: 1.5, size_m: [0.9, 0.7], image: chelsea}
  - {kind: window, area: bedroom, wall: south, at_m: 2.5, z_m: 1.6, size_m: [1.2, 1.0]}
  - {kind: shelf, area: living, wall: east, at_m: 3.0, size_m: [2.0, 0.4, 2.0]}
  - {kind: desk, area: living, wall: north, at_m: 9.5, size_m: [1.6, 0.8, 0.75]}
  - {kind: picture, area: living, wall: south, at_m: 8.5, z_m: 1.5, size_m: [1.0, 0.75], image: astronaut}
  - {kind: whiteboard, area: living, wall: north, at_m: 6.5, z_m: 1.5, size_m: [1.2, 0.8]}
trajectories:
  - name: bed_to_living
    description: round the bedroom, through the door into the living room and round it
    speed_mps: 0.6
    waypoints_m: [[1.4, 1.4], [3.0, 3.3], [4.0, 2.0], [6.5, 2.0], [9.5, 4.3], [10.8, 1.5], [8.0, 0.5]]
