"""blendsynth inside a host that loaded USD first (usdview, a DCC, a pyblish host).

Such a host has composed typed prims, so USD's schema registry is built
before blendsynth's plugin can be registered. Everything must still work, and
write the same bytes as a process that imported blendsynth first.
"""

from __future__ import annotations

import pytest
import json
import os
import subprocess
import sys
import textwrap

from test_plugin_and_recipes import write_recipe_stage
from usd_helpers import SAMPLES

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

GOOD = ("Good", ["/Chars/Ada", "/Chars/Bram"], "./good.usdc")

HOST = textwrap.dedent(
    """
    import json, os, sys, warnings
    from pxr import Usd, UsdGeom
    samples, recipe, out = sys.argv[1:4]
    host_stage = Usd.Stage.Open(os.path.join(samples, "Ada.usdc"))    # the host's own scene, open first
    assert any(p.IsA(UsdGeom.Mesh) for p in host_stage.Traverse())  # the schema registry is built now
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import blendsynth
        from blendsynth import Session
        from blendsynth.hosts import hooks
        import blendsynth.hosts.pyblish
        import pyblish.api, pyblish.util
    training = [os.path.join(samples, n + ".usdc") for n in ("Ada", "Bram", "Cleo")]
    session = Session(os.path.join(samples, "sculpt.usdc"), training)
    session.solve()
    session.write(os.path.join(out, "session.usdc"))
    results = hooks.publish(recipe)
    pyblish.api.deregister_all_plugins()
    pyblish.api.deregister_all_paths()
    blendsynth.hosts.pyblish.register()
    context = pyblish.api.Context()
    context.data["currentFile"] = recipe
    pyblish.util.publish(context)
    from blendsynth.stage.pictures import ResultView
    view = ResultView(os.path.join(out, "session.usdc"))   # reads the ResultAPI back in this process
    print(json.dumps({
        "registered": blendsynth.SCHEMAS_REGISTERED,
        "warnings": [str(w.message) for w in caught],
        "hooks": [(r.step, r.success, r.messages) for r in results],
        "pyblish": [(r["plugin"].__name__, r["success"], str(r["error"]) if r["error"] else None) for r in context.data["results"]],
        "characters": list(view.meshes[0][2]),
    }))
    """
)


def test_a_host_that_opened_stages_before_importing_blendsynth_writes_publishes_and_reads(tmp_path):
    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [GOOD])
    out = tmp_path / "out"
    out.mkdir()
    res = subprocess.run([sys.executable, "-c", HOST, SAMPLES, str(recipe), str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["registered"] is False  # the host's registry was built first: this is that case
    assert got["warnings"] == []
    assert all(ok for _, ok, _ in got["hooks"]), got["hooks"]
    assert [s for s, _, _ in got["hooks"]] == ["collect", "validate", "extract", "integrate"]
    assert [(p, ok) for p, ok, _ in got["pyblish"] if "Blendsynth" in p] == [
        ("CollectBlendsynthRecipes", True),
        ("ValidateBlendsynthRecipe", True),
        ("ExtractBlendsynthCharacter", True),
        ("IntegrateBlendsynthCharacter", True),
    ], got["pyblish"]
    assert got["characters"] == ["Ada", "Bram", "Cleo"]
    assert (tmp_path / "good.usdc").exists()


@pytest.mark.kernels
def test_a_host_writes_the_same_result_as_a_process_that_imported_blendsynth_first(tmp_path):
    script = textwrap.dedent(
        """
        import os, sys
        samples, out, first = sys.argv[1], sys.argv[2], sys.argv[3] == "host"
        if first:
            from pxr import Usd, UsdGeom
            host_stage = Usd.Stage.Open(os.path.join(samples, "Ada.usdc"))
            assert any(p.IsA(UsdGeom.Mesh) for p in host_stage.Traverse())
        from blendsynth.cli import main
        sys.exit(main(["synth", "--target", os.path.join(samples, "sculpt.usdc"), "--training",
                       *[os.path.join(samples, n + ".usdc") for n in ("Ada", "Bram", "Cleo")],
                       "--output", out, "--quiet"]))
        """
    )
    outs = []
    for mode in ("host", "plain"):
        (tmp_path / mode).mkdir()
        out = tmp_path / mode / "New.usda"
        res = subprocess.run([sys.executable, "-c", script, SAMPLES, str(out), mode], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        outs.append(out.read_text())
    assert "BlendsynthResultAPI" in outs[0]
    assert outs[0] == outs[1]


def test_the_plugin_path_command_names_the_folder_hosts_add_to_pxr_pluginpath_name(tmp_path):
    res = subprocess.run([sys.executable, "-m", "blendsynth", "plugin-path"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    folder = res.stdout.strip()
    assert os.path.isfile(os.path.join(folder, "plugInfo.json"))
    # a host started with it lists the schemas even though its registry is built first
    script = "from pxr import Usd; import sys; r = Usd.SchemaRegistry(); sys.exit(0 if r.IsAppliedAPISchema('BlendsynthRecipeAPI') else 3)"
    env = dict(os.environ, PXR_PLUGINPATH_NAME=folder)
    assert subprocess.run([sys.executable, "-c", script], env=env).returncode == 0
