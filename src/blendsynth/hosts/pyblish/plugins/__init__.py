"""pyblish plugin folder: pyblish.api.register_plugin_path(blendsynth.hosts.pyblish.PLUGIN_PATH) discovers the modules here."""
