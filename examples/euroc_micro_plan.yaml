# Real frames: the 95-frame EuRoC V1_01 snippet of ../shared/data (raw stereo, rectified by the pipeline),
# two detectors and two Ncut thresholds. The recording has no area annotation (areas.csv), so the tasks
# are run but not evaluated (truth: none): the table gives the area changes detected and the frames/s.
#
#   vision-submaps batch examples/euroc_micro_plan.yaml --out euroc_batch --workers 2
sequences:
  - path: ../../shared/data/sequences/euroc_v101_micro
    name: euroc_v101_micro
    truth: none
detectors: [default, paper]
grid:
  areas.ncut_max: [0.25, 0.3]
# Each worker process is one core: the front end works on both images in that process instead of the right
# one in a child process of its own (a second core it does not have). The results are the same.
set: [frontend.experimental.parallel_detect=false]
