"""Pictures: UV-space maps and preview renders (``oiio`` is the only OpenImageIO importer)."""
