"""Design optimization: design variables and the NLP on the harmonic-balance equations."""
