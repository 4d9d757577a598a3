"""Where the ground is: the local frame (geodesy through PROJ) and the terrain (the DEM's
own bilinear surface, its tiles, voids and lines of sight). Imports nothing of the planner."""
