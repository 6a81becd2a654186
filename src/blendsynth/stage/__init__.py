"""The USD edge of blendsynth: the only package that imports ``pxr``.

Importing it (anything that reads or writes stages does: the command line, ``Session``,
the pipeline hooks, the pyblish plugins) registers blendsynth's schema plugin and its
UsdValidation checks first, so a stage opened afterwards lists the schemas; ``import
blendsynth`` alone (the numerics) never loads USD.
"""

from .schema import register_schemas

SCHEMAS_REGISTERED = register_schemas()  # before any stage is opened
