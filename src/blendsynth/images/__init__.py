"""Pictures: UV-space maps and preview renders (``oiio`` is the only OpenImageIO importer)."""

from ..geometry import kernels as _kernels

# the skin textures' pyramid filters (images/_pyramid_kernel.c): one switch with the geometry's kernels
_kernels.register("_pyramid_kernel", __name__)
