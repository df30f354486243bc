# A loop: a lab and a meeting room joined by two parallel corridors.
name: ring
description: Lab and meeting room joined by a north and a south corridor; walks come back to the start.
seed: 37
height_m: 2.7
areas:
  - name: lab
    box_m: [0.0, 0.0, 6.0, 7.0]
    wall: {texture: concrete, colour: [214, 214, 220]}
    floor: {texture: tiles, colour: [150, 160, 170]}
    ceiling: {texture: panels, colour: [226, 226, 226]}
    exposure: 1.0
    scatter: {pictures: 2, posters: 4, blobs: 6, clocks: 1}
  - name: north_corridor
    box_m: [6.0, 4.5, 14.0, 7.0]
    wall: {texture: wallpaper, colour: [222, 196, 150]}
    floor: {texture: carpet, colour: [60, 80, 110]}
    ceiling: {texture: ceiling, colour: [230, 228, 220]}
    exposure: 0.9
    scatter: {pictures: 4, posters: 3, blobs: 6}
  - name: meeting_room
    box_m: [14.0, 0.0, 20.0, 7.0]
    wall: {texture: plaster, colour: [150, 180, 200]}
    floor: {texture: wood, colour: [170, 130, 90]}
    ceiling: {texture: ceiling, colour: [232, 232, 236]}
    exposure: 1.1
    scatter: {pictures: 4, posters: 2, blobs: 6, clocks: 1}
  - name: south_corridor
    box_m: [6.0, 0.0, 14.0, 2.5]
    wall: {texture: brick, colour: [190, 186, 176]}
    floor: {texture: tiles, colour: [110, 100, 95]}
    ceiling: {texture: panels, colour: [210, 210, 205]}
    exposure: 0.85
    scatter: {pictures: 3, posters: 4, blobs: 6}
doors:
  - {between: [lab, north_corridor], at_m: 5.75, width_m: 1.4, height_m: 2.1}
  - {between: [lab, south_corridor], at_m: 1.25, width_m: 1.4, height_m: 2.1}
  - {between: [north_corridor, meeting_room], at_m: 5.75, width_m: 1.4, height_m: 2.1}
  - {between: [south_corridor, meeting_room], at_m: 1.25, width_m: 1.4, height_m: 2.1}
decorations:
  - {kind: shelf, area: lab, wall: west, at_m: 3.5, size_m: [1.6, 0.45, 1.8], colour: [170, 170, 175]}
  - {kind: desk, area: lab, wall: south, at_m: 3.0, size_m: [1.8, 0.8, 0.8], colour: [200, 200, 200]}
  - {kind: whiteboard, area: lab, wall: north, at_m: 2.5, z_m: 1.5, size_m: [1.8, 1.0]}
  - {kind: picture, area: lab, wall: west, at_m: 6.0, z_m: 1.5, size_m: [0.7, 0.9], image: rocket}
  - {kind: desk, area: meeting_room, wall: east, at_m: 3.5, size_m: [2.0, 0.9, 0.75]}
  - {kind: window, area: meeting_room, wall: north, at_m: 17.0, z_m: 1.6, size_m: [2.0, 1.1]}
  - {kind: picture, area: meeting_room, wall: south, at_m: 17.0, z_m: 1.5, size_m: [1.1, 0.8], image: hubble_deep_field}
  - {kind: cabinet, area: north_corridor, wall: north, at_m: 10.0, size_m: [1.2, 0.45, 1.0]}
trajectories:
  - name: loop
    description: lab, north corridor, meeting room, south corridor and back into the lab
    speed_mps: 0.8
    waypoints_m: [[2.0, 2.5], [3.0, 5.0], [5.0, 5.75], [10.0, 5.75], [15.0, 5.75], [17.0, 4.5], [16.5, 2.0], [14.5, 1.25], [10.0, 1.25], [5.0, 1.25], [3.0, 2.2], [2.0, 4.0]]
