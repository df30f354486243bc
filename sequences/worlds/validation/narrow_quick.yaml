# Validation world: three rooms behind narrow (0.8 m) doors, walked at a brisk pace (1.4 m/s).
name: narrow_quick
description: Storeroom, lab and server room joined by 0.8 m doors; a fast walk through all three.
seed: 1301
height_m: 2.6
min_clearance_m: 0.33
areas:
  - name: storeroom
    box_m: [0.0, 0.0, 6.0, 5.0]
    wall: {texture: concrete, colour: [180, 180, 172]}
    floor: {texture: tiles, colour: [160, 150, 130]}
    ceiling: {texture: panels, colour: [220, 220, 216]}
    exposure: 0.95
    scatter: {pictures: 2, posters: 3, blobs: 5}
  - name: lab
    box_m: [6.0, -0.5, 11.5, 6.0]
    wall: {texture: wallpaper, colour: [225, 215, 190]}
    floor: {texture: wood, colour: [140, 100, 65]}
    ceiling: {texture: ceiling, colour: [234, 232, 226]}
    exposure: 1.05
    scatter: {pictures: 3, posters: 2, blobs: 5, clocks: 1}
  - name: server_room
    box_m: [7.0, 6.0, 11.5, 10.5]
    wall: {texture: plaster, colour: [160, 175, 195]}
    floor: {texture: carpet, colour: [50, 55, 60]}
    ceiling: {texture: panels, colour: [210, 212, 215]}
    exposure: 0.85
    scatter: {pictures: 1, posters: 2, blobs: 4}
doors:
  - {between: [storeroom, lab], at_m: 2.5, width_m: 0.8, height_m: 2.0}
  - {between: [lab, server_room], at_m: 9.0, width_m: 0.8, height_m: 2.0}
decorations:
  - {kind: shelf, area: storeroom, wall: north, at_m: 1.5, size_m: [2.0, 0.5, 2.1], colour: [130, 130, 140]}
  - {kind: shelf, area: storeroom, wall: south, at_m: 2.0, size_m: [2.0, 0.5, 2.1], colour: [110, 80, 50]}
  - {kind: cabinet, area: storeroom, wall: west, at_m: 2.5, size_m: [1.2, 0.5, 1.1]}
  - {kind: picture, area: storeroom, wall: north, at_m: 4.2, z_m: 1.5, size_m: [0.8, 0.6], image: gravel}
  - {kind: desk, area: lab, wall: south, at_m: 8.0, size_m: [1.8, 0.8, 0.85], colour: [185, 185, 190]}
  - {kind: desk, area: lab, wall: east, at_m: 1.5, size_m: [1.6, 0.8, 0.85], colour: [185, 185, 190]}
  - {kind: whiteboard, area: lab, wall: north, at_m: 7.3, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: picture, area: lab, wall: east, at_m: 4.2, z_m: 1.5, size_m: [0.9, 0.7], image: immunohistochemistry}
  - {kind: poster, area: lab, wall: south, at_m: 10.5, z_m: 1.5, size_m: [0.6, 0.85]}
  - {kind: cabinet, area: server_room, wall: north, at_m: 8.2, size_m: [1.0, 0.8, 2.0], colour: [40, 40, 45]}
  - {kind: cabinet, area: server_room, wall: north, at_m: 9.4, size_m: [1.0, 0.8, 2.0], colour: [40, 40, 45]}
  - {kind: cabinet, area: server_room, wall: east, at_m: 7.8, size_m: [1.2, 0.8, 2.0], colour: [60, 60, 70]}
  - {kind: picture, area: server_room, wall: west, at_m: 8.5, z_m: 1.5, size_m: [0.7, 0.5], image: text}
trajectories:
  - name: brisk
    description: storeroom, east through a 0.8 m door into the lab, north through a 0.8 m door into the server room
    speed_mps: 1.4
    waypoints_m: [[1.0, 2.5], [2.5, 3.7], [4.6, 3.6], [3.5, 1.7], [4.8, 2.5], [7.2, 2.5], [8.6, 1.6], [10.0, 2.6], [10.2, 4.6], [7.5, 4.9], [7.2, 3.5], [8.8, 3.4], [9.0, 5.2], [9.0, 6.8], [10.0, 8.0], [8.0, 8.6], [8.0, 7.2]]
