# Two rooms joined by a corridor: a kitchen at the west end, a library at the east end.
name: two_rooms
description: Kitchen, corridor and library in a row; doors at both ends of the corridor.
seed: 23
height_m: 2.6
areas:
  - name: kitchen
    box_m: [0.0, 0.0, 6.0, 5.0]
    wall: {texture: wallpaper, colour: [196, 214, 190]}
    floor: {texture: tiles, colour: [200, 196, 186]}
    ceiling: {texture: ceiling, colour: [236, 236, 232]}
    exposure: 1.05
    scatter: {pictures: 3, posters: 2, blobs: 4, clocks: 1}
  - name: corridor
    box_m: [6.0, 1.3, 14.0, 3.7]
    wall: {texture: plaster, colour: [176, 176, 170]}
    floor: {texture: carpet, colour: [96, 60, 52]}
    ceiling: {texture: panels, colour: [214, 214, 210]}
    exposure: 0.9
    scatter: {pictures: 4, posters: 4, blobs: 7}
  - name: library
    box_m: [14.0, -0.5, 21.0, 5.5]
    wall: {texture: brick, colour: [168, 112, 92]}
    floor: {texture: wood, colour: [120, 84, 52]}
    ceiling: {texture: ceiling, colour: [224, 220, 210]}
    exposure: 0.8
    scatter: {pictures: 2, posters: 1, blobs: 3, clocks: 1}
doors:
  - {between: [kitchen, corridor], at_m: 2.5, width_m: 1.4, height_m: 2.1}
  - {between: [corridor, library], at_m: 2.5, width_m: 1.4, height_m: 2.1}
decorations:
  - {kind: cabinet, area: kitchen, wall: north, at_m: 1.6, size_m: [2.2, 0.6, 0.9], colour: [230, 230, 225]}
  - {kind: cabinet, area: kitchen, wall: west, at_m: 1.5, size_m: [1.2, 0.6, 0.9], colour: [150, 60, 50]}
  - {kind: window, area: kitchen, wall: south, at_m: 3.0, z_m: 1.6, size_m: [1.6, 1.0]}
  - {kind: picture, area: kitchen, wall: west, at_m: 3.6, z_m: 1.5, size_m: [0.8, 0.6], image: coffee}
  - {kind: shelf, area: library, wall: north, at_m: 16.0, size_m: [1.8, 0.4, 2.1]}
  - {kind: shelf, area: library, wall: north, at_m: 18.2, size_m: [1.8, 0.4, 2.1], colour: [120, 85, 55]}
  - {kind: cabinet, area: library, wall: east, at_m: 3.0, size_m: [1.6, 0.5, 1.2], colour: [90, 60, 40]}
  - {kind: picture, area: library, wall: east, at_m: 3.0, z_m: 1.75, size_m: [1.0, 0.7], image: moon}
  - {kind: poster, area: library, wall: east, at_m: 0.6, z_m: 1.5, size_m: [0.6, 0.85]}
  - {kind: desk, area: library, wall: south, at_m: 19.0, size_m: [1.6, 0.8, 0.75]}
  - {kind: picture, area: library, wall: south, at_m: 16.2, z_m: 1.5, size_m: [1.0, 0.75], image: chelsea}
  - {kind: clock, area: corridor, wall: east, at_m: 2.5, z_m: 2.36, size_m: [0.3, 0.3]}
  - {kind: poster, area: corridor, wall: east, at_m: 1.52, z_m: 1.5, size_m: [0.3, 0.45]}
  - {kind: whiteboard, area: corridor, wall: north, at_m: 10.0, z_m: 1.45, size_m: [1.2, 0.8]}
trajectories:
  - name: through
    description: kitchen, along the corridor, into the library and round its desk
    speed_mps: 0.75
    waypoints_m: [[1.5, 3.4], [3.0, 2.0], [5.0, 2.5], [8.0, 2.5], [12.5, 2.5], [15.5, 2.5], [18.0, 3.4], [19.5, 2.0], [17.5, 1.3]]
  - name: return
    description: from the library's east side back along the corridor into the kitchen
    speed_mps: 0.6
    waypoints_m: [[19.8, 1.5], [18.5, 3.6], [16.0, 2.5], [13.0, 2.5], [7.5, 2.5], [4.5, 2.5], [2.5, 1.5], [1.5, 3.2]]
