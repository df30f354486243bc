# Validation world: three rooms in a U; the route turns 90 degrees right just after each door.
name: ushape
description: Studio, gym and storeroom around a U; east door then south door, turning right after each.
seed: 223
height_m: 2.6
areas:
  - name: studio
    box_m: [0.0, 3.0, 6.0, 8.0]
    wall: {texture: wallpaper, colour: [180, 200, 220]}
    floor: {texture: wood, colour: [160, 118, 78]}
    ceiling: {texture: ceiling, colour: [236, 236, 232]}
    exposure: 1.0
    scatter: {pictures: 3, posters: 2, blobs: 4, clocks: 1}
  - name: gym
    box_m: [6.0, 0.0, 12.0, 8.0]
    height_m: 3.0
    wall: {texture: brick, colour: [175, 130, 105]}
    floor: {texture: carpet, colour: [60, 90, 70]}
    ceiling: {texture: panels, colour: [215, 215, 210]}
    exposure: 0.9
    scatter: {pictures: 3, posters: 4, blobs: 6}
  - name: storeroom
    box_m: [2.0, -5.0, 12.0, 0.0]
    wall: {texture: concrete, colour: [165, 170, 160]}
    floor: {texture: tiles, colour: [150, 145, 135]}
    ceiling: {texture: ceiling, colour: [210, 210, 205]}
    exposure: 0.8
    scatter: {pictures: 2, posters: 3, blobs: 5, clocks: 1}
doors:
  - {between: [studio, gym], at_m: 5.5, width_m: 1.3, height_m: 2.1}
  - {between: [gym, storeroom], at_m: 8.0, width_m: 1.3, height_m: 2.1}
decorations:
  - {kind: shelf, area: studio, wall: north, at_m: 2.0, size_m: [1.6, 0.4, 1.9]}
  - {kind: desk, area: studio, wall: west, at_m: 5.5, size_m: [1.4, 0.7, 0.75], colour: [200, 190, 170]}
  - {kind: picture, area: studio, wall: south, at_m: 3.0, z_m: 1.5, size_m: [1.0, 0.75], image: astronaut}
  - {kind: window, area: studio, wall: north, at_m: 4.6, z_m: 1.6, size_m: [1.3, 1.0]}
  - {kind: whiteboard, area: gym, wall: north, at_m: 9.5, z_m: 1.6, size_m: [1.8, 1.0]}
  - {kind: cabinet, area: gym, wall: east, at_m: 4.0, size_m: [1.6, 0.5, 1.0], colour: [60, 60, 70]}
  - {kind: picture, area: gym, wall: east, at_m: 1.6, z_m: 1.6, size_m: [0.9, 0.7], image: rocket}
  - {kind: poster, area: gym, wall: west, at_m: 2.0, z_m: 1.5, size_m: [0.6, 0.85]}
  - {kind: shelf, area: storeroom, wall: south, at_m: 5.0, size_m: [2.0, 0.5, 2.2], colour: [130, 130, 135]}
  - {kind: shelf, area: storeroom, wall: south, at_m: 9.5, size_m: [1.8, 0.5, 2.2], colour: [115, 85, 55]}
  - {kind: cabinet, area: storeroom, wall: west, at_m: -2.5, size_m: [1.2, 0.5, 1.2]}
  - {kind: picture, area: storeroom, wall: north, at_m: 4.0, z_m: 1.5, size_m: [0.8, 0.6], image: coins}
trajectories:
  - name: around_u
    description: across the studio, east door into the gym, right turn, south door into the storeroom, right turn
    speed_mps: 0.7
    waypoints_m: [[1.2, 4.2], [3.0, 6.2], [4.6, 5.5], [6.0, 5.5], [7.3, 5.5], [8.0, 4.6], [8.0, 2.0], [8.0, 0.0], [8.0, -1.2], [7.0, -2.0], [5.0, -2.2], [3.4, -2.6]]
