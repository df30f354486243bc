# Validation world: a corridor with two rooms off it; the walk revisits the first room through the same door.
name: return_trip
description: East-west corridor, a workshop south of it and an office north of it; workshop, office, workshop again.
seed: 829
height_m: 2.7
min_clearance_m: 0.45
areas:
  - name: corridor
    box_m: [0.0, 5.0, 17.0, 7.3]
    wall: {texture: plaster, colour: [200, 196, 182]}
    floor: {texture: tiles, colour: [120, 120, 115]}
    ceiling: {texture: panels, colour: [224, 224, 220]}
    exposure: 0.95
    scatter: {pictures: 4, posters: 4, blobs: 6}
  - name: workshop
    box_m: [1.5, -1.0, 8.0, 5.0]
    wall: {texture: brick, colour: [150, 110, 90]}
    floor: {texture: wood, colour: [125, 90, 58]}
    ceiling: {texture: ceiling, colour: [218, 216, 208]}
    exposure: 0.9
    scatter: {pictures: 2, posters: 3, blobs: 5, clocks: 1}
  - name: office
    box_m: [9.0, 7.3, 15.5, 12.5]
    wall: {texture: wallpaper, colour: [190, 210, 228]}
    floor: {texture: carpet, colour: [60, 72, 90]}
    ceiling: {texture: ceiling, colour: [236, 236, 236]}
    exposure: 1.1
    scatter: {pictures: 3, posters: 1, blobs: 4, clocks: 1}
doors:
  - {between: [corridor, workshop], at_m: 5.0, width_m: 1.1, height_m: 2.1}
  - {between: [corridor, office], at_m: 12.0, width_m: 1.1, height_m: 2.1}
decorations:
  - {kind: cabinet, area: workshop, wall: west, at_m: 1.0, size_m: [1.6, 0.6, 1.0], colour: [80, 80, 90]}
  - {kind: shelf, area: workshop, wall: south, at_m: 3.5, size_m: [2.0, 0.45, 2.0], colour: [140, 140, 150]}
  - {kind: desk, area: workshop, wall: east, at_m: 1.5, size_m: [1.8, 0.8, 0.9], colour: [170, 130, 80]}
  - {kind: whiteboard, area: workshop, wall: north, at_m: 3.0, z_m: 1.5, size_m: [1.4, 0.9]}
  - {kind: picture, area: workshop, wall: south, at_m: 6.5, z_m: 1.5, size_m: [0.8, 0.6], image: coins}
  - {kind: picture, area: corridor, wall: south, at_m: 10.0, z_m: 1.5, size_m: [0.7, 0.5], image: moon}
  - {kind: poster, area: corridor, wall: north, at_m: 6.5, z_m: 1.5, size_m: [0.5, 0.7]}
  - {kind: clock, area: corridor, wall: west, at_m: 6.15, z_m: 2.3, size_m: [0.3, 0.3]}
  - {kind: window, area: corridor, wall: east, at_m: 6.15, z_m: 1.6, size_m: [1.2, 1.0]}
  - {kind: desk, area: office, wall: north, at_m: 10.8, size_m: [1.6, 0.8, 0.75]}
  - {kind: desk, area: office, wall: north, at_m: 13.5, size_m: [1.6, 0.8, 0.75], colour: [200, 200, 200]}
  - {kind: shelf, area: office, wall: east, at_m: 10.0, size_m: [1.8, 0.4, 2.0]}
  - {kind: picture, area: office, wall: west, at_m: 10.0, z_m: 1.5, size_m: [1.0, 0.75], image: chelsea}
  - {kind: window, area: office, wall: north, at_m: 12.2, z_m: 1.7, size_m: [1.6, 1.0]}
trajectories:
  - name: a_b_a
    description: corridor, workshop, corridor, office, corridor, back into the workshop through the same door
    speed_mps: 0.7
    waypoints_m: [[1.0, 6.15], [3.5, 6.15], [4.6, 6.0], [5.0, 5.4], [5.0, 4.2], [5.2, 2.5], [6.8, 0.9], [4.0, 0.4], [3.2, 2.2], [4.8, 3.6], [5.0, 4.4], [5.0, 5.6], [5.6, 6.15], [9.0, 6.15], [11.4, 6.2], [12.0, 6.7], [12.0, 8.2], [13.6, 9.3], [11.0, 10.6], [10.6, 9.0], [11.8, 8.0], [12.0, 7.4], [12.0, 6.6], [11.2, 6.15], [7.0, 6.15], [5.5, 6.05], [5.0, 5.5], [5.0, 4.3], [4.6, 2.5], [3.0, 1.6]]
