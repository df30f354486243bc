# Validation world: A -> B -> back into A through the same door (a revisit along one trajectory).
name: revisit
description: Lab and a store room east of it; the walk goes into the store and comes back to the lab.
seed: 303
height_m: 2.7
areas:
  - name: lab
    box_m: [0.0, 0.0, 7.0, 6.0]
    wall: {texture: concrete, colour: [220, 220, 212]}
    floor: {texture: tiles, colour: [140, 150, 160]}
    ceiling: {texture: panels, colour: [228, 228, 228]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 3, blobs: 6, clocks: 1}
  - name: store
    box_m: [7.0, 0.5, 12.5, 5.5]
    wall: {texture: brick, colour: [180, 150, 120]}
    floor: {texture: wood, colour: [110, 80, 50]}
    ceiling: {texture: ceiling, colour: [215, 212, 205]}
    exposure: 0.85
    scatter: {pictures: 2, posters: 3, blobs: 5}
doors:
  - {between: [lab, store], at_m: 3.0, width_m: 1.4}
decorations:
  - {kind: shelf, area: lab, wall: north, at_m: 2.0, size_m: [1.8, 0.45, 2.0]}
  - {kind: desk, area: lab, wall: south, at_m: 3.5, size_m: [1.8, 0.8, 0.8], colour: [190, 190, 195]}
  - {kind: whiteboard, area: lab, wall: west, at_m: 3.0, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: picture, area: lab, wall: north, at_m: 5.0, z_m: 1.5, size_m: [0.8, 0.6], image: retina}
  - {kind: shelf, area: store, wall: east, at_m: 3.0, size_m: [1.8, 0.45, 2.1], colour: [100, 75, 50]}
  - {kind: cabinet, area: store, wall: north, at_m: 10.0, size_m: [1.4, 0.5, 1.2]}
  - {kind: picture, area: store, wall: south, at_m: 10.0, z_m: 1.5, size_m: [0.9, 0.7], image: hubble_deep_field}
trajectories:
  - name: there_and_back
    description: lab, into the store and round it, back through the same door into the lab
    speed_mps: 0.7
    waypoints_m: [[1.5, 1.5], [3.0, 4.5], [5.5, 3.0], [8.7, 3.0], [11.0, 1.6], [11.4, 4.2], [9.3, 4.4], [8.6, 3.0], [5.5, 3.0], [3.0, 4.6], [1.5, 2.5]]
