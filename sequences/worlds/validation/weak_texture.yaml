# Validation world: two plain, sparsely decorated rooms on either side of a richly textured one.
name: weak_texture
description: Plain plaster room, richly decorated gallery, plain painted room, in a row with doors.
seed: 505
height_m: 2.6
areas:
  - name: plain_west
    box_m: [0.0, 0.0, 6.0, 5.0]
    wall: {texture: plaster, colour: [232, 230, 225]}
    floor: {texture: carpet, colour: [170, 168, 160]}
    ceiling: {texture: ceiling, colour: [240, 240, 238]}
    exposure: 1.0
    scatter: {pictures: 1, blobs: 1}
  - name: gallery
    box_m: [6.0, -0.5, 12.0, 5.5]
    wall: {texture: brick, colour: [170, 110, 90]}
    floor: {texture: wood, colour: [130, 90, 55]}
    ceiling: {texture: panels, colour: [220, 220, 214]}
    exposure: 0.9
    scatter: {pictures: 5, posters: 4, blobs: 8, clocks: 1}
  - name: plain_east
    box_m: [12.0, 0.0, 17.0, 5.0]
    wall: {texture: plaster, colour: [215, 225, 235]}
    floor: {texture: carpet, colour: [150, 150, 155]}
    ceiling: {texture: ceiling, colour: [238, 238, 240]}
    exposure: 1.05
    scatter: {posters: 1}
doors:
  - {between: [plain_west, gallery], at_m: 2.5, width_m: 1.3}
  - {between: [gallery, plain_east], at_m: 2.5, width_m: 1.3}
decorations:
  - {kind: shelf, area: gallery, wall: north, at_m: 8.0, size_m: [1.8, 0.4, 2.1]}
  - {kind: shelf, area: gallery, wall: south, at_m: 10.0, size_m: [1.6, 0.4, 1.9], colour: [110, 80, 50]}
  - {kind: picture, area: gallery, wall: north, at_m: 10.5, z_m: 1.6, size_m: [1.0, 0.8], image: astronaut}
  - {kind: whiteboard, area: gallery, wall: south, at_m: 7.5, z_m: 1.5, size_m: [1.2, 0.8]}
trajectories:
  - name: plain_rich_plain
    description: plain room, through the gallery, into the second plain room
    speed_mps: 0.65
    waypoints_m: [[1.5, 1.5], [3.5, 3.6], [4.8, 2.5], [7.5, 2.5], [9.8, 4.0], [10.5, 2.5], [13.3, 2.5], [15.5, 3.6]]
