"""The track space: nodes in 2-D or over terrain, their encodings, the altitude band, and the
kernels that evaluate a track."""
