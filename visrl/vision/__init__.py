"""Vision: the colour-threshold encoder, the camera noise model, and the cameras."""
