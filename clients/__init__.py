"""Clients of the motion server: web viewer, recorder, renderer, monitor, control."""
