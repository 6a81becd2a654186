"""blendsynth's pyblish plugins: collect recipe prims, validate, extract, integrate.

Loaded either as ``blendsynth.hosts.pyblish.plugins.blendsynth_recipes`` (by
``blendsynth.hosts.pyblish.register()``) or by pyblish's discovery from its folder
(which runs this file on its own, so it imports blendsynth absolutely).
"""

import tempfile

import pyblish.api

from blendsynth.job import publish as steps

FAMILY = steps.FAMILY


class CollectBlendsynthRecipes(pyblish.api.ContextPlugin):
    """Every recipe prim (BlendsynthRecipeAPI) of the stage in context.data["currentFile"] becomes an instance.

    Outputs are confined to the folder of the layer that authors them unless
    context.data["blendsynthOutputRoot"] names another root or
    context.data["blendsynthAllowAnyOutput"] is true.
    """

    label = "blendsynth recipes"
    order = pyblish.api.CollectorOrder

    def process(self, context: pyblish.api.Context) -> None:
        path = context.data.get("currentFile")
        if not path:
            raise ValueError('context.data["currentFile"] names no stage to collect blendsynth recipes from')
        root, anywhere = context.data.get("blendsynthOutputRoot"), bool(context.data.get("blendsynthAllowAnyOutput"))
        for found in steps.collect(path, root, anywhere):
            instance = context.create_instance(found.name, family=FAMILY)
            instance.data["blendsynth"] = found
            instance.data["label"] = found.prim_path
            self.log.info("collected %s", found.name)


class ValidateBlendsynthRecipe(pyblish.api.InstancePlugin):
    """The recipe reads, blendsynth's checks pass, and its output is never an input nor the recipe stage."""

    label = "blendsynth recipe is valid"
    order = pyblish.api.ValidatorOrder
    families = [FAMILY]

    def process(self, instance: pyblish.api.Instance) -> None:
        errors = steps.validate(instance.data["blendsynth"])
        for e in errors:
            self.log.error(e)
        if errors:
            raise ValueError(errors[0] if len(errors) == 1 else f"{errors[0]} (and {len(errors) - 1} more)")


class ExtractBlendsynthCharacter(pyblish.api.InstancePlugin):
    """Synthesize the character into a staging folder (instance.data["stagingDir"])."""

    label = "blendsynth synthesize"
    order = pyblish.api.ExtractorOrder
    families = [FAMILY]

    def process(self, instance: pyblish.api.Instance) -> None:
        staging = instance.data.get("stagingDir") or tempfile.mkdtemp(prefix="blendsynth-staging-")
        instance.data["stagingDir"] = staging
        staged = steps.extract(instance.data["blendsynth"], staging)
        report = instance.data["blendsynth"].report
        for w in report.warnings if report else []:
            self.log.warning(w)
        self.log.info("staged %s", staged)


class IntegrateBlendsynthCharacter(pyblish.api.InstancePlugin):
    """Move the staged result to the recipe's output by atomic rename."""

    label = "blendsynth publish"
    order = pyblish.api.IntegratorOrder
    families = [FAMILY]

    def process(self, instance: pyblish.api.Instance) -> None:
        output = steps.integrate(instance.data["blendsynth"])
        instance.data["published"] = output
        self.log.info("published %s", output)


PLUGINS = (CollectBlendsynthRecipes, ValidateBlendsynthRecipe, ExtractBlendsynthCharacter, IntegrateBlendsynthCharacter)
