# Validation world: reception -> open-plan office -> meeting room; left turn just after the second door.
name: office_suite
description: Small reception, a large open-plan office and a meeting room off its east wall.
seed: 237
height_m: 2.7
areas:
  - name: reception
    box_m: [0.0, 0.0, 5.0, 5.0]
    wall: {texture: plaster, colour: [225, 210, 185]}
    floor: {texture: tiles, colour: [205, 200, 190]}
    ceiling: {texture: ceiling, colour: [238, 236, 230]}
    exposure: 1.1
    scatter: {pictures: 3, posters: 1, blobs: 3, clocks: 1}
  - name: open_office
    box_m: [5.0, -2.0, 14.5, 7.0]
    height_m: 3.0
    wall: {texture: concrete, colour: [185, 190, 195]}
    floor: {texture: carpet, colour: [95, 95, 110]}
    ceiling: {texture: panels, colour: [224, 224, 220]}
    exposure: 0.95
    scatter: {pictures: 5, posters: 4, blobs: 8, clocks: 1}
  - name: meeting
    box_m: [14.5, 1.0, 20.0, 8.0]
    wall: {texture: wallpaper, colour: [200, 170, 170]}
    floor: {texture: wood, colour: [110, 75, 50]}
    ceiling: {texture: ceiling, colour: [228, 226, 220]}
    exposure: 0.85
    scatter: {pictures: 2, posters: 2, blobs: 3}
doors:
  - {between: [reception, open_office], at_m: 2.5, width_m: 1.4, height_m: 2.1}
  - {between: [open_office, meeting], at_m: 3.0, width_m: 1.2, height_m: 2.1}
decorations:
  - {kind: desk, area: reception, wall: west, at_m: 2.5, size_m: [1.8, 0.8, 1.0], colour: [150, 110, 80]}
  - {kind: picture, area: reception, wall: north, at_m: 2.5, z_m: 1.55, size_m: [1.1, 0.8], image: chelsea}
  - {kind: shelf, area: reception, wall: south, at_m: 1.5, size_m: [1.2, 0.35, 1.6]}
  - {kind: desk, area: open_office, wall: north, at_m: 7.5, size_m: [1.6, 0.8, 0.75]}
  - {kind: desk, area: open_office, wall: north, at_m: 10.0, size_m: [1.6, 0.8, 0.75], colour: [200, 200, 200]}
  - {kind: desk, area: open_office, wall: south, at_m: 9.0, size_m: [1.6, 0.8, 0.75]}
  - {kind: shelf, area: open_office, wall: south, at_m: 12.5, size_m: [1.8, 0.4, 2.0], colour: [100, 80, 60]}
  - {kind: whiteboard, area: open_office, wall: east, at_m: 5.5, z_m: 1.5, size_m: [1.6, 1.0]}
  - {kind: window, area: open_office, wall: north, at_m: 12.5, z_m: 1.7, size_m: [1.6, 1.1]}
  - {kind: cabinet, area: open_office, wall: west, at_m: -0.8, size_m: [1.4, 0.5, 1.1], colour: [80, 100, 120]}
  - {kind: whiteboard, area: meeting, wall: north, at_m: 17.5, z_m: 1.5, size_m: [2.0, 1.1]}
  - {kind: picture, area: meeting, wall: east, at_m: 4.5, z_m: 1.5, size_m: [0.9, 0.7], image: retina}
  - {kind: cabinet, area: meeting, wall: south, at_m: 18.0, size_m: [1.4, 0.5, 0.9], colour: [160, 140, 120]}
  - {kind: poster, area: meeting, wall: west, at_m: 6.5, z_m: 1.5, size_m: [0.6, 0.85]}
trajectories:
  - name: reception_office_meeting
    description: through the reception, across the open-plan office, east door into the meeting room, left turn
    speed_mps: 0.75
    waypoints_m: [[1.5, 1.2], [2.8, 3.6], [3.8, 2.5], [5.0, 2.5], [7.5, 2.5], [10.0, 1.0], [12.5, 3.0], [14.5, 3.0], [15.7, 3.0], [16.4, 3.8], [16.6, 6.2], [18.0, 6.7]]
