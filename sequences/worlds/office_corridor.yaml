# An office opening onto a long corridor.
name: office_corridor
description: Office with bookshelves and pictures, door in its east wall to a plain corridor.
seed: 11
height_m: 2.7
areas:
  - name: office
    box_m: [0.0, 0.0, 7.0, 5.5]
    wall: {texture: plaster, colour: [214, 200, 168]}
    floor: {texture: wood, colour: [150, 108, 68]}
    ceiling: {texture: panels, colour: [222, 222, 216]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 2, blobs: 4, clocks: 1}
  - name: corridor
    box_m: [7.0, 1.5, 18.0, 4.0]
    wall: {texture: concrete, colour: [150, 165, 180]}
    floor: {texture: tiles, colour: [120, 120, 125]}
    ceiling: {texture: ceiling, colour: [210, 212, 215]}
    exposure: 0.85
    scatter: {pictures: 3, posters: 5, blobs: 8}
doors:
  - between: [office, corridor]
    at_m: 2.75
    width_m: 1.4
    height_m: 2.1
decorations:
  - {kind: shelf, area: office, wall: north, at_m: 2.0, size_m: [1.6, 0.4, 1.9]}
  - {kind: shelf, area: office, wall: west, at_m: 3.6, size_m: [1.2, 0.35, 1.7], colour: [110, 80, 55]}
  - {kind: desk, area: office, wall: south, at_m: 4.5, size_m: [1.5, 0.7, 0.75]}
  - {kind: picture, area: office, wall: east, at_m: 0.9, z_m: 1.5, size_m: [0.9, 0.7], image: astronaut}
  - {kind: window, area: office, wall: north, at_m: 5.2, z_m: 1.55, size_m: [1.4, 1.1]}
  - {kind: whiteboard, area: office, wall: west, at_m: 1.3, z_m: 1.45, size_m: [1.4, 0.9]}
  - {kind: picture, area: corridor, wall: north, at_m: 12.0, z_m: 1.5, size_m: [0.8, 0.6], image: coffee}
  - {kind: cabinet, area: corridor, wall: south, at_m: 16.5, size_m: [1.0, 0.45, 1.1]}
trajectories:
  - name: room_to_corridor
    description: walk around the office, then out of the east door and down the corridor
    speed_mps: 0.7
    waypoints_m: [[1.5, 1.6], [4.0, 1.8], [5.0, 3.6], [2.5, 3.8], [3.5, 2.8], [6.0, 2.75], [9.0, 2.75], [15.0, 2.75]]
  - name: corridor_to_room
    description: walk back up the corridor and into the office
    speed_mps: 0.8
    waypoints_m: [[17.0, 2.75], [8.5, 2.75], [5.5, 2.75], [4.0, 3.5], [1.5, 2.5]]
