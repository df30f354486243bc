# Validation world: four rooms in a row, each joined to the next by an ordinary (0.9-1.1 m) door.
name: chain
description: Reading room, print room, seminar room and tea room in a row; a straight walk through all four.
seed: 517
height_m: 2.7
min_clearance_m: 0.4
areas:
  - name: reading
    box_m: [0.0, 0.0, 5.0, 5.0]
    wall: {texture: wallpaper, colour: [214, 200, 170]}
    floor: {texture: carpet, colour: [110, 60, 60]}
    ceiling: {texture: ceiling, colour: [232, 230, 224]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 1, blobs: 4, clocks: 1}
  - name: print_room
    box_m: [5.0, -0.5, 10.5, 5.5]
    wall: {texture: concrete, colour: [190, 196, 200]}
    floor: {texture: tiles, colour: [150, 155, 150]}
    ceiling: {texture: panels, colour: [222, 222, 218]}
    exposure: 1.1
    scatter: {pictures: 2, posters: 3, blobs: 5}
  - name: seminar
    box_m: [10.5, 0.3, 15.5, 4.7]
    height_m: 2.9
    wall: {texture: plaster, colour: [170, 190, 175]}
    floor: {texture: wood, colour: [150, 110, 70]}
    ceiling: {texture: ceiling, colour: [236, 236, 232]}
    exposure: 0.9
    scatter: {pictures: 2, posters: 2, blobs: 4, clocks: 1}
  - name: tea_room
    box_m: [15.5, -0.5, 20.5, 5.5]
    wall: {texture: brick, colour: [176, 128, 100]}
    floor: {texture: tiles, colour: [205, 195, 175]}
    ceiling: {texture: panels, colour: [226, 224, 218]}
    exposure: 0.85
    scatter: {pictures: 3, posters: 2, blobs: 4}
doors:
  - {between: [reading, print_room], at_m: 2.5, width_m: 1.0, height_m: 2.1}
  - {between: [print_room, seminar], at_m: 2.5, width_m: 0.9, height_m: 2.1}
  - {between: [seminar, tea_room], at_m: 2.5, width_m: 1.1, height_m: 2.1}
decorations:
  - {kind: shelf, area: reading, wall: north, at_m: 1.5, size_m: [1.8, 0.4, 2.1], colour: [120, 85, 55]}
  - {kind: shelf, area: reading, wall: north, at_m: 3.5, size_m: [1.6, 0.4, 2.1]}
  - {kind: desk, area: reading, wall: south, at_m: 2.5, size_m: [1.6, 0.8, 0.75]}
  - {kind: picture, area: reading, wall: west, at_m: 2.5, z_m: 1.5, size_m: [0.9, 0.7], image: astronaut}
  - {kind: cabinet, area: print_room, wall: south, at_m: 7.0, size_m: [1.8, 0.6, 1.0], colour: [220, 220, 215]}
  - {kind: cabinet, area: print_room, wall: north, at_m: 8.5, size_m: [1.2, 0.6, 1.3], colour: [70, 90, 120]}
  - {kind: whiteboard, area: print_room, wall: north, at_m: 6.5, z_m: 1.5, size_m: [1.4, 0.9]}
  - {kind: poster, area: print_room, wall: south, at_m: 9.5, z_m: 1.5, size_m: [0.6, 0.85]}
  - {kind: window, area: seminar, wall: south, at_m: 13.0, z_m: 1.7, size_m: [2.0, 1.1]}
  - {kind: whiteboard, area: seminar, wall: north, at_m: 13.0, z_m: 1.5, size_m: [2.0, 1.1]}
  - {kind: desk, area: seminar, wall: north, at_m: 11.6, size_m: [1.4, 0.7, 0.75], colour: [180, 180, 185]}
  - {kind: picture, area: seminar, wall: south, at_m: 11.3, z_m: 1.5, size_m: [0.8, 0.6], image: rocket}
  - {kind: cabinet, area: tea_room, wall: north, at_m: 17.5, size_m: [2.4, 0.6, 0.9], colour: [200, 60, 50]}
  - {kind: shelf, area: tea_room, wall: south, at_m: 19.0, size_m: [1.2, 0.35, 1.8], colour: [160, 160, 160]}
  - {kind: picture, area: tea_room, wall: east, at_m: 1.2, z_m: 1.5, size_m: [0.8, 0.6], image: coffee}
  - {kind: clock, area: tea_room, wall: east, at_m: 3.8, z_m: 2.2, size_m: [0.35, 0.35]}
trajectories:
  - name: straight_through
    description: west to east through all four rooms, door after door
    speed_mps: 0.7
    waypoints_m: [[0.9, 3.2], [2.5, 2.6], [4.0, 2.5], [6.0, 2.5], [8.0, 2.9], [9.6, 2.5], [11.5, 2.5], [13.0, 2.2], [14.6, 2.5], [16.5, 2.5], [18.5, 2.0], [19.6, 2.6]]
