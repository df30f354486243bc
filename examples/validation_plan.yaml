# The area detector over every world the project validates it on: the six shipped cases, the project's
# validation worlds (sequences/worlds/validation, each along its first trajectory) and worldgen's six
# scenarios (../shared/worldgen, a second renderer; rendered into ~/.cache/vision_submaps/worldgen on first
# use), with the default detector and Eq. (8) alone.
#
#   vision-submaps batch examples/validation_plan.yaml --out validation_batch --workers 2
#
# Rendering everything the first time takes hours on 2 cores (the renders are cached); add
# `max_frames: 200` for a quick look.
sequences:
  # the six shipped cases (vision-submaps generate --list)
  - {world: office_corridor, trajectory: room_to_corridor}
  - {world: office_corridor, trajectory: corridor_to_room}
  - {world: ring, trajectory: loop}
  - {world: studio, trajectory: tour}
  - {world: two_rooms, trajectory: through}
  - {world: two_rooms, trajectory: return}
  # the project's validation worlds (paths from this file's folder; their first trajectory)
  - world: ../sequences/worlds/validation/big_hall_alcoves.yaml
  - world: ../sequences/worlds/validation/chain.yaml
  - world: ../sequences/worlds/validation/direct.yaml
  - world: ../sequences/worlds/validation/double_doors.yaml
  - world: ../sequences/worlds/validation/long_stay.yaml
  - world: ../sequences/worlds/validation/lshape.yaml
  - world: ../sequences/worlds/validation/narrow_quick.yaml
  - world: ../sequences/worlds/validation/office_suite.yaml
  - world: ../sequences/worlds/validation/return_trip.yaml
  - world: ../sequences/worlds/validation/revisit.yaml
  - world: ../sequences/worlds/validation/square_hall.yaml
  - world: ../sequences/worlds/validation/tee_corridor.yaml
  - world: ../sequences/worlds/validation/ushape.yaml
  - world: ../sequences/worlds/validation/weak_texture.yaml
  - world: ../sequences/worlds/validation/wide_opening.yaml
  # worldgen's validation scenarios by key
  - worldgen: V1
  - worldgen: V2
  - worldgen: V3
  - worldgen: V4
  - worldgen: V5
  - worldgen: V6
detectors: [default, paper]
# Each worker process is one core: the front end works on both images in that process instead of the right
# one in a child process of its own (a second core it does not have). The results are the same.
set: [frontend.experimental.parallel_detect=false]
