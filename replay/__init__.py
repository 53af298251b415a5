"""slopewatch.replay: offline replay, the paper's figures, validation, strength reduction, sweeps."""
