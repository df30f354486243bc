# Validation world: the studio room walked for five laps (2520 frames at 20 Hz): no area transition at all, and
# the per-frame cost of a long stay in one area.
name: long_stay
description: The studio room (one large room with furniture and art on every wall), walked for a long time.
seed: 41
height_m: 2.8
areas:
  - name: studio
    box_m: [0.0, 0.0, 9.0, 7.0]
    wall: {texture: brick, colour: [214, 206, 196]}
    floor: {texture: wood, colour: [160, 120, 80]}
    ceiling: {texture: panels, colour: [230, 230, 226]}
    exposure: 1.0
    scatter: {pictures: 5, posters: 4, blobs: 8, clocks: 1}
decorations:
  - {kind: shelf, area: studio, wall: north, at_m: 2.0, size_m: [1.8, 0.4, 2.0]}
  - {kind: cabinet, area: studio, wall: east, at_m: 2.0, size_m: [1.4, 0.5, 1.0], colour: [60, 90, 120]}
  - {kind: desk, area: studio, wall: south, at_m: 6.5, size_m: [1.6, 0.8, 0.75]}
  - {kind: window, area: studio, wall: north, at_m: 6.5, z_m: 1.6, size_m: [2.0, 1.2]}
  - {kind: whiteboard, area: studio, wall: west, at_m: 4.5, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: picture, area: studio, wall: south, at_m: 2.5, z_m: 1.5, size_m: [1.0, 0.8], image: astronaut}
trajectories:
  - name: five_laps
    description: five laps round the room, each with a turn through its middle
    speed_mps: 0.7
    waypoints_m: [
      [1.5, 1.5], [7.5, 1.8], [7.8, 5.2], [1.6, 5.4], [1.8, 3.0], [4.5, 3.5], [6.0, 2.8],
      [4.0, 2.0], [7.5, 1.8], [7.8, 5.2], [1.6, 5.4], [1.8, 3.0], [4.5, 3.5], [6.0, 2.8],
      [4.0, 2.0], [7.5, 1.8], [7.8, 5.2], [1.6, 5.4], [1.8, 3.0], [4.5, 3.5], [6.0, 2.8],
      [4.0, 2.0], [7.5, 1.8], [7.8, 5.2], [1.6, 5.4], [1.8, 3.0], [4.5, 3.5], [6.0, 2.8],
      [4.0, 2.0], [7.5, 1.8], [7.8, 5.2], [1.6, 5.4], [1.8, 3.0], [4.5, 3.5], [6.0, 2.8]
    ]
