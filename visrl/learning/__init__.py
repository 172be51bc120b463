"""Learning: the batched tabular learner, its per-episode log and the epsilon schedule."""
