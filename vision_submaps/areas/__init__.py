"""Area detection: covisibility graph, normalized spectral cut, evidence, free space and the topological map."""
