# Validation world: a lounge opening at 2.8 m width into an atrium, then a door into a 14 m narrow corridor.
name: wide_opening
description: Lounge and atrium joined by a wide opening; a long narrow corridor leaves the atrium.
seed: 404
height_m: 2.8
areas:
  - name: lounge
    box_m: [0.0, 0.0, 6.0, 6.0]
    wall: {texture: wallpaper, colour: [210, 190, 160]}
    floor: {texture: carpet, colour: [90, 60, 50]}
    ceiling: {texture: ceiling, colour: [232, 230, 224]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 2, blobs: 5, clocks: 1}
  - name: atrium
    box_m: [6.0, -1.0, 12.0, 7.0]
    wall: {texture: concrete, colour: [200, 205, 210]}
    floor: {texture: tiles, colour: [180, 175, 165]}
    ceiling: {texture: panels, colour: [228, 228, 228]}
    exposure: 1.1
    scatter: {pictures: 3, posters: 3, blobs: 6}
  - name: corridor
    box_m: [12.0, 2.1, 26.0, 3.9]
    wall: {texture: plaster, colour: [185, 185, 175]}
    floor: {texture: tiles, colour: [110, 110, 115]}
    ceiling: {texture: ceiling, colour: [212, 212, 210]}
    exposure: 0.85
    scatter: {pictures: 4, posters: 5, blobs: 8}
doors:
  - {between: [lounge, atrium], at_m: 3.0, width_m: 2.8, height_m: 2.3}
  - {between: [atrium, corridor], at_m: 3.0, width_m: 1.3}
decorations:
  - {kind: shelf, area: lounge, wall: west, at_m: 3.0, size_m: [1.8, 0.4, 2.0]}
  - {kind: picture, area: lounge, wall: north, at_m: 2.5, z_m: 1.5, size_m: [1.0, 0.75], image: coffee}
  - {kind: cabinet, area: lounge, wall: south, at_m: 3.0, size_m: [1.2, 0.5, 0.9], colour: [60, 40, 30]}
  - {kind: window, area: atrium, wall: north, at_m: 9.0, z_m: 1.7, size_m: [2.2, 1.2]}
  - {kind: desk, area: atrium, wall: south, at_m: 9.0, size_m: [1.8, 0.8, 0.75]}
  - {kind: picture, area: atrium, wall: east, at_m: 0.5, z_m: 1.5, size_m: [0.9, 0.7], image: moon}
  - {kind: whiteboard, area: corridor, wall: north, at_m: 18.0, z_m: 1.45, size_m: [1.2, 0.8]}
trajectories:
  - name: lounge_atrium_corridor
    description: round the lounge, through the wide opening across the atrium, then down the narrow corridor
    speed_mps: 0.8
    waypoints_m: [[1.5, 1.5], [3.5, 4.5], [4.8, 3.0], [7.5, 3.0], [9.5, 5.0], [10.2, 3.0], [11.0, 3.0], [25.0, 3.0]]
