"""blendsynth's codeless USD schema plugin (generated from schemas/schema.usda by schemas/generate.py)."""
