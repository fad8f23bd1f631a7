"""The co-simulation: FMU instances, the coupling plan, the stepping loop, pacing, stop signals, port maps."""
