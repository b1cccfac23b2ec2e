"""The learned warm start at plan time: encode a problem, predict cubic coefficients, replay them."""
