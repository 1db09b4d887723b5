"""Visualisation: the meshcat viewer and matplotlib figures (optional extras)."""
