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
UV_PRIMVAR = "st"  # read: the UVs that maps are baked in and masks are painted in
#: Primvars of the first training character that are not copied to the result:
#: we author our own colours, and its normals would be wrong on the new shape.
NOT_COPIED_PRIMVARS = frozenset({"primvars:displayColor", "primvars:displayOpacity", "primvars:normals"})

# --- layer metadata -------------------------------------------------------------------
PROVENANCE_KEY = "blendsynth"  # key in customLayerData
#: key in customLayerData (true) of a sculpt stage a host wrote for a job (Publish's NAME.sculpt.usdc):
#: blendsynth's own file, never a training character (stage.library skips it)
SCULPT_MARK = "blendsynthSculpt"

# --- prim names of the output asset ------------------------------------------------
SKELETON_NAME = "Skel"
ANIMATION_NAME = "Anim"
#: The scope of the result's materials (its composed skin textures), under the root.
LOOKS_SCOPE = "Looks"

#: Frames the preview animation spends on each expression (ramp up, then down).
FRAMES_PER_EXPRESSION = 10
TIME_CODES_PER_SECOND = 24.0

# --- schemas (schemas/schema.usda) ---------------------------------------------------
RECIPE_API = "BlendsynthRecipeAPI"
RESULT_API = "BlendsynthResultAPI"
RECIPE_TRAINING = "blendsynth:recipe:training"
RECIPE_OUTPUT = "blendsynth:recipe:output"
#: The option attributes (blendsynth:recipe:<name>) come from the option table:
#: blendsynth.options.recipe_attribute.
RESULT_VERSION = "blendsynth:version"
RESULT_ITERATIONS = "blendsynth:solver:iterations"
RESULT_STOP_REASON = "blendsynth:solver:stopReason"
RESULT_ENERGY = "blendsynth:solver:energy"
RESULT_MEAN_RESIDUAL = "blendsynth:solver:meanResidual"

#: Recipe stages written by --save-recipe: the sculpt and the training characters
RECIPE_TARGET_PRIM = "Sculpt"
RECIPE_TRAINING_SCOPE = "Training"

# --- the look variants on result meshes ------------------------------------------
VIEW_VARIANT_SET = "blendsynthView"
VIEW_PLAIN = "plain"
VIEW_DOMINANT = "dominant"
VIEW_RESIDUAL = "residual"
VIEW_WEIGHT_PREFIX = "weight_"  # + character identifier
