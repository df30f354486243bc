"""The stereo rig model (intrinsics, extrinsics, rectification) and its file formats."""
