"""Observer RGB-D camera model and renderer, colour-blob detector, camera and detector nodes."""
