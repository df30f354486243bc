# Validation world: a square hall with a door in its north wall (kitchen) and one in its east wall (store).
name: square_hall
description: Square hall; into the kitchen through the north wall, back into the hall, out through the east wall into the store.
seed: 241
height_m: 2.8
min_clearance_m: 0.5
areas:
  - name: hall
    box_m: [0.0, 0.0, 8.0, 8.0]
    height_m: 3.0
    wall: {texture: plaster, colour: [205, 215, 200]}
    floor: {texture: wood, colour: [150, 115, 80]}
    ceiling: {texture: panels, colour: [228, 228, 222]}
    exposure: 1.0
    scatter: {pictures: 4, posters: 3, blobs: 6, clocks: 1}
  - name: kitchen
    box_m: [1.0, 8.0, 7.0, 12.0]
    wall: {texture: brick, colour: [185, 150, 130]}
    floor: {texture: tiles, colour: [210, 205, 195]}
    ceiling: {texture: ceiling, colour: [236, 236, 232]}
    exposure: 1.1
    scatter: {pictures: 2, posters: 1, blobs: 3, clocks: 1}
  - name: store
    box_m: [8.0, 0.5, 12.5, 6.0]
    wall: {texture: concrete, colour: [155, 160, 165]}
    floor: {texture: carpet, colour: [110, 70, 60]}
    ceiling: {texture: ceiling, colour: [205, 205, 200]}
    exposure: 0.8
    scatter: {pictures: 2, posters: 3, blobs: 5}
doors:
  - {between: [hall, kitchen], at_m: 4.0, width_m: 1.3, height_m: 2.1}
  - {between: [hall, store], at_m: 3.0, width_m: 1.2, height_m: 2.1}
decorations:
  - {kind: shelf, area: hall, wall: west, at_m: 4.0, size_m: [2.0, 0.45, 2.2]}
  - {kind: picture, area: hall, wall: south, at_m: 4.0, z_m: 1.6, size_m: [1.2, 0.9], image: camera}
  - {kind: cabinet, area: hall, wall: north, at_m: 6.6, size_m: [1.2, 0.5, 1.0], colour: [120, 60, 60]}
  - {kind: window, area: hall, wall: east, at_m: 6.8, z_m: 1.7, size_m: [1.0, 1.0]}
  - {kind: cabinet, area: kitchen, wall: north, at_m: 3.5, size_m: [2.6, 0.6, 0.9], colour: [235, 235, 228]}
  - {kind: cabinet, area: kitchen, wall: east, at_m: 10.5, size_m: [1.2, 0.6, 0.9], colour: [60, 90, 120]}
  - {kind: picture, area: kitchen, wall: west, at_m: 10.0, z_m: 1.5, size_m: [0.8, 0.6], image: coffee}
  - {kind: window, area: kitchen, wall: north, at_m: 5.8, z_m: 1.6, size_m: [1.2, 0.9]}
  - {kind: shelf, area: store, wall: east, at_m: 2.2, size_m: [1.8, 0.5, 2.1], colour: [140, 140, 145]}
  - {kind: shelf, area: store, wall: north, at_m: 10.5, size_m: [2.0, 0.5, 2.1], colour: [110, 80, 50]}
  - {kind: picture, area: store, wall: south, at_m: 10.8, z_m: 1.5, size_m: [0.8, 0.6], image: gravel}
trajectories:
  - name: kitchen_then_store
    description: across the hall, north door into the kitchen and round it, back into the hall, east door into the store
    speed_mps: 0.8
    waypoints_m: [[1.5, 1.5], [3.0, 4.5], [4.0, 6.6], [4.0, 8.0], [4.0, 9.3], [4.8, 10.7], [5.9, 10.4], [4.7, 9.7], [4.0, 9.0], [4.0, 8.0], [4.0, 6.5], [5.0, 4.0], [6.6, 3.0], [8.0, 3.0], [9.6, 3.0], [10.8, 3.6], [10.6, 4.8]]
