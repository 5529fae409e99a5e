"""Robot models built from the asset packs, each with its constants in one module."""
