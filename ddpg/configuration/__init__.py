"""Configuration: the pydantic models, presets, grids, search spaces and the generated reference."""
