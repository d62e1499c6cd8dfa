"""Clients of the motion server: subscriber, web viewer, recorder, timeline, exporters, renderer,
monitor, control (docs/clients.md)."""
