# Validation world: white walls with soft shading and few posters (low contrast), room -> corridor -> room.
name: white_walls
description: Two white-walled rooms joined by a white corridor, two posters per area at most, no furniture.
seed: 707
height_m: 2.6
min_clearance_m: 0.45  # 1.0 m doors
areas:
  - name: ward
    box_m: [0.0, 0.0, 6.0, 5.0]
    wall: {texture: plaster, colour: [236, 236, 232]}
    floor: {texture: tiles, colour: [205, 205, 200]}
    ceiling: {texture: ceiling, colour: [242, 242, 240]}
    exposure: 1.0
    scatter: {posters: 2}
  - name: corridor
    box_m: [6.0, 1.4, 16.0, 3.6]
    wall: {texture: plaster, colour: [230, 232, 234]}
    floor: {texture: tiles, colour: [200, 202, 204]}
    ceiling: {texture: ceiling, colour: [240, 240, 240]}
    exposure: 0.95
    scatter: {posters: 2}
  - name: office
    box_m: [16.0, 0.0, 21.0, 5.0]
    wall: {texture: plaster, colour: [238, 236, 230]}
    floor: {texture: tiles, colour: [210, 208, 200]}
    ceiling: {texture: ceiling, colour: [242, 242, 240]}
    exposure: 1.0
    scatter: {posters: 1, pictures: 1}
doors:
  - {between: [ward, corridor], at_m: 2.5, width_m: 1.0}
  - {between: [office, corridor], at_m: 2.5, width_m: 1.0}
trajectories:
  - name: ward_corridor_office
    description: around the ward, through the corridor, into the office
    speed_mps: 0.6
    waypoints_m: [[1.5, 1.5], [4.0, 1.5], [4.5, 3.5], [2.0, 3.5], [3.0, 2.5], [5.2, 2.5], [8.0, 2.5], [14.0, 2.5], [17.0, 2.5], [19.0, 3.5]]
