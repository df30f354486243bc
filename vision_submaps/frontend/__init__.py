"""Front end: region landmarks (MSER ellipses), descriptors, stereo matching and triangulation."""
