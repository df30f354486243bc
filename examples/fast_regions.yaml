# Faster region detection, for runs where speed matters more than the last landmarks: MSER runs on the images
# at half size (a quarter of the pixels), and each region it keeps is measured again at full size (the
# full-size pixels beyond the grey level MSER chose, grown from the region's most extreme pixel).
#
#   vision-submaps run SEQ --out RESULTS --config examples/fast_regions.yaml
#
# Measured against the defaults (docs/frontend.md, "Half-size MSER, regions measured again at full size"):
# region detection 10.3 instead of 32.6 ms an image on rendered frames, 9.4-10.1 instead of 7.8-8.7 frames/s
# end to end on the default world; 24.1 instead of 31.4 stereo landmarks a rendered frame, 36 of 39
# transitions found instead of 37 on the validation table (median ATE 0.12 % against 0.10 %).
frontend:
  regions:
    experimental:
      mser_upsample: 0.5
      full_res_regions: true
  sparse_regions:
    experimental:
      mser_upsample: 0.5
      full_res_regions: true
