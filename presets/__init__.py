"""The shipped cost presets: one JSON file per preset, installed as package data.

Data, not code: `workbench.presets.find_preset` finds a file here by its name.
"""
