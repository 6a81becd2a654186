"""Every USD name blendsynth reads or writes, in one place."""

from __future__ import annotations

#: Scope under a character root holding expressions authored as plain Meshes:
#: ``<root>/Expressions/<expression>`` (a Mesh for one-mesh characters, or a prim
#: whose descendants mirror the character's mesh paths for several meshes).
EXPRESSIONS_SCOPE = "Expressions"

# --- result primvars and attributes on every output Mesh ---------------------------
NAMESPACE = "blendsynth"
WEIGHTS_PRIMVAR = "blendsynth:weights"  # float[], vertex, elementSize = number of characters
WEIGHT_PRIMVAR_PREFIX = "blendsynth:weight:"  # + character identifier: float[], vertex
LABEL_PRIMVAR = "blendsynth:label"  # int[], vertex: row of blendsynth:labelSets
RESIDUAL_PRIMVAR = "blendsynth:residual"  # float[], vertex
CHARACTERS_ATTR = "blendsynth:characters"  # token[]: column order of the weights
LABEL_SETS_ATTR = "blendsynth:labelSets"  # int[] (L * setSize): character indices of each label
SET_SIZE_ATTR = "blendsynth:setSize"  # int
DISPLAY_COLOR = "displayColor"

# --- layer metadata -------------------------------------------------------------------
PROVENANCE_KEY = "blendsynth"  # key in customLayerData

# --- prim names of the output asset ------------------------------------------------
SKELETON_NAME = "Skel"
ANIMATION_NAME = "Anim"
INBETWEEN_PREFIX = "inbetweens:"

#: Frames the preview animation spends on each expression (ramp up, then down).
FRAMES_PER_EXPRESSION = 10
TIME_CODES_PER_SECOND = 24.0
