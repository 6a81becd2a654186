"""``blendsynth blender-extension``: the Blender 4.2+ extension zip, made from this installation.

The zip holds ``blender_manifest.toml``, a two-function ``__init__.py`` (the add-on itself is
``blendsynth.hosts.blender.addon``, inside the blendsynth wheel) and ``wheels/``: blendsynth and every
distribution it needs at run time that Blender does not ship, each re-packed from the files
installed here (their RECORD), so the extension carries exactly the versions this machine runs,
for its platform and Python, without a download. Blender installs the wheels itself (no pip).

Blender's Python must be the one these wheels were built for: Blender 4.2 LTS to 4.5 run Python
3.11, so the command refuses to build from another Python.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import importlib.metadata as metadata
import io
import os
import re
import sys
import sysconfig
import zipfile
from dataclasses import dataclass

from ...errors import InputError, OutputError

EXTENSION_ID = "blendsynth"
BLENDER_VERSION_MIN = "4.2.0"
#: the first Blender the extension does not support (the manifest's bound is exclusive: "Blender
#: version that the extension does not support, earlier versions are supported", schema 1.0.0):
#: 4.2 LTS to 4.5 LTS run the Python 3.11 its compiled wheels are built for
BLENDER_VERSION_MAX = "5.0.0"
#: the Python of the Blender releases the extension supports (4.2 LTS .. 4.5 LTS)
BLENDER_PYTHON = (3, 11)
#: distributions Blender 4.2 ships in its own Python (its bundled site-packages; the bpy wheel
#: requires the same): never bundled, since Blender's own copy comes first on sys.path (an
#: extension's site-packages is appended at its end) and an extension's would never load
BLENDER_SHIPS = frozenset({"numpy", "requests", "certifi", "charset-normalizer", "idna", "urllib3", "zstandard", "cython"})
#: Blender's platform names (blender_ext.py's ``platform_from_this_system``) by sysconfig platform
PLATFORMS = {
    "linux-x86_64": "linux-x64",
    "linux-aarch64": "linux-arm64",
    "macosx-arm64": "macos-arm64",
    "macosx-x86_64": "macos-x64",
    "win-amd64": "windows-x64",
    "win-arm64": "windows-arm64",
}
#: what the add-on does with files, as Blender shows it before enabling (the manifest's permission)
FILES_PERMISSION = "Read training characters and sculpts, write the new character"
#: the oldest numpy the extension's wheels run with, inside Blender (whose own numpy they use; the
#: extension never bundles one). scipy 1.17 declares numpy>=1.26.4. OpenImageIO 3.2 declares
#: numpy>=2, but Blender unpacks wheels without resolving requirements, and its pybind11 bindings
#: import numpy at run time: checked with numpy 1.26.4 (Blender 4.2's series) reading and writing
#: pixels, and scipy's sparse LU, from this installation's wheels (decision 022)
NUMPY_MIN = (1, 26, 4)


def numpy_refusal(version: str) -> str | None:
    """The one line refusing a Blender whose numpy ``version`` is older than ``NUMPY_MIN``, else None."""
    have = tuple(int(p) for p in re.findall(r"\d+", version)[:3])
    if have >= NUMPY_MIN:
        return None
    want = ".".join(map(str, NUMPY_MIN))
    return (
        f"blendsynth needs numpy {want} or later (its scipy and OpenImageIO wheels); this Blender's Python has numpy {version}: "
        "use Blender 4.2 or later"
    )


#: zlib level of the wheels: 1 packs usd-core and scipy (270 MB) to within 10% of level 6's size, several times faster (decision 018)
COMPRESS_LEVEL = 1
_NOT_PACKED = ("INSTALLER", "REQUESTED", "RECORD", "direct_url.json")


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement(text: str):
    try:
        from packaging.requirements import Requirement

        return Requirement(text)
    except ImportError:  # pip vendors packaging; every environment that installed blendsynth has pip
        from pip._vendor.packaging.requirements import Requirement as Vendored

        return Vendored(text)


def runtime_distributions(root: str = "blendsynth") -> list[metadata.Distribution]:
    """``root`` and every distribution it needs at run time here (requirements whose markers hold,
    no extras), depth first, without those Blender ships."""
    seen: dict[str, metadata.Distribution] = {}

    def visit(name: str) -> None:
        key = _canonical(name)
        if key in seen or key in BLENDER_SHIPS:
            return
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            raise InputError(f"{root} needs {name}, which is not installed in {sys.executable}; install it and build again") from None
        seen[key] = dist
        for text in dist.requires or []:
            req = _requirement(text)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                visit(req.name)

    visit(root)
    return list(seen.values())


@dataclass
class PackedWheel:
    """A wheel written from installed files: its file name and bytes."""

    filename: str
    data: bytes


def _record_line(path: str, data: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return [path, f"sha256={digest}", str(len(data))]


def _zip(files: list[tuple[str, bytes]], dist_info: str) -> bytes:
    record = io.StringIO()
    writer = csv.writer(record, lineterminator="\n")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for path, data in sorted(files):
            z.writestr(zipfile.ZipInfo(path, date_time=(1980, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED, COMPRESS_LEVEL)
            writer.writerow(_record_line(path, data))
        writer.writerow([f"{dist_info}/RECORD", "", ""])
        z.writestr(zipfile.ZipInfo(f"{dist_info}/RECORD", date_time=(1980, 1, 1, 0, 0, 0)), record.getvalue())
    return buf.getvalue()


def _installed_files(dist: metadata.Distribution) -> list[tuple[str, str]]:
    """(path in the wheel, file on disk) of what ``dist`` installed into site-packages."""
    out = []
    for f in dist.files or []:
        rel = str(f).replace(os.sep, "/")
        if rel.startswith("../") or "__pycache__/" in rel or rel.endswith(".pyc"):
            continue  # scripts, headers outside site-packages; byte code Blender compiles itself
        if rel.split("/")[-1] in _NOT_PACKED and rel.split("/")[0].endswith(".dist-info"):
            continue
        out.append((rel, str(dist.locate_file(f))))
    return out


def _editable_package_files(dist: metadata.Distribution) -> list[tuple[str, str]] | None:
    """(path in the wheel, file) of an editable install's package, from its source folder; None
    when ``dist`` is installed normally (its RECORD lists the package's files)."""
    import json

    url = json.loads(dist.read_text("direct_url.json") or "{}")
    if not url.get("dir_info", {}).get("editable"):  # PEP 610: how pip says an install is editable
        return None
    top = (dist.read_text("top_level.txt") or dist.metadata["Name"]).split()[0]
    import importlib

    module_file = importlib.import_module(top).__file__
    if module_file is None:  # a namespace package: no folder to pack
        return None
    folder = os.path.dirname(module_file)
    out = []
    for here, dirs, names in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for n in sorted(names):
            if n.endswith((".pyc", ".c", ".h", ".o")):
                continue
            path = os.path.join(here, n)
            out.append((f"{top}/{os.path.relpath(path, folder).replace(os.sep, '/')}", path))
    dist_info = f"{_wheel_name(dist.metadata['Name'])}-{dist.version}.dist-info"
    for n in ("METADATA", "entry_points.txt", "top_level.txt"):
        text = dist.read_text(n)
        if text is not None:
            out.append((f"{dist_info}/{n}", _virtual(n, text)))
    return out


class _virtual(str):
    """A file whose content is given (an editable install's metadata), not read from disk."""

    text: str

    def __new__(cls, name: str, text: str):
        obj = super().__new__(cls, name)
        obj.text = text
        return obj


def _wheel_name(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name)


def platform_tag() -> str:
    return sysconfig.get_platform().replace("-", "_").replace(".", "_")


def _tags(dist: metadata.Distribution, has_binaries: bool) -> str:
    """The wheel's compressed tag (``cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64``)."""
    wheel = dist.read_text("WHEEL") or ""
    tags = [line.split(":", 1)[1].strip() for line in wheel.splitlines() if line.startswith("Tag:")]
    py = f"cp{sys.version_info.major}{sys.version_info.minor}"
    if not tags or any(t.endswith("-none-any") for t in tags) and has_binaries:  # an editable install says py3-none-any
        tags = [f"{py}-{py}-{platform_tag()}" if has_binaries else "py3-none-any"]
    parts = [t.split("-") for t in tags]
    return "-".join(".".join(dict.fromkeys(p[i] for p in parts)) for i in range(3))


def pack_wheel(dist: metadata.Distribution) -> PackedWheel:
    """A wheel of ``dist`` as installed here (an editable install: from its source folder)."""
    files = _editable_package_files(dist)
    editable = files is not None
    if files is None:
        files = _installed_files(dist)
    content = []
    for rel, path in files:
        data = path.text.encode() if isinstance(path, _virtual) else open(path, "rb").read()
        content.append((rel, data))
    has_binaries = any(rel.endswith((".so", ".pyd", ".dylib")) for rel, _ in content)
    tag = _tags(dist, has_binaries)
    name = _wheel_name(dist.metadata["Name"])
    dist_info = f"{name}-{dist.version}.dist-info"
    if editable or not any(rel == f"{dist_info}/WHEEL" for rel, _ in content):
        content = [(r, d) for r, d in content if r != f"{dist_info}/WHEEL"]
        wheel = ["Wheel-Version: 1.0", "Generator: blendsynth blender-extension", f"Root-Is-Purelib: {'false' if has_binaries else 'true'}"]
        py, abi, plats = tag.split("-")
        wheel += [f"Tag: {p}-{a}-{pl}" for p in py.split(".") for a in abi.split(".") for pl in plats.split(".")]
        content.append((f"{dist_info}/WHEEL", ("\n".join(wheel) + "\n").encode()))
    return PackedWheel(f"{name}-{dist.version}-{tag}.whl", _zip(content, dist_info))


def blender_platform() -> str:
    plat = sysconfig.get_platform()
    for prefix, name in PLATFORMS.items():
        if plat == prefix or (prefix.startswith("macosx") and plat.startswith("macosx") and plat.endswith(prefix.split("-")[1])):
            return name
    raise InputError(f"Blender has no extension platform for {plat}; build on Linux, macOS or Windows (x64 or arm64)")


def maintainer() -> str:
    """The manifest's maintainer ("Name <email>", as Blender asks): blendsynth's own metadata
    (pyproject's maintainers, else authors), else just "blendsynth" (no contact: enough to install
    from disk; extensions.blender.org wants one, decision 022)."""
    meta = metadata.distribution("blendsynth").metadata
    for key in ("Maintainer-email", "Author-email", "Maintainer", "Author"):
        if key in meta and meta[key]:
            return str(meta[key]).split(",")[0].strip()
    return "blendsynth"


def manifest(version: str, license_expression: str, wheels: list[str], platform: str) -> str:
    """blender_manifest.toml (schema 1.0.0, Blender's extension format since 4.2)."""
    quoted = ",\n".join(f'    "./wheels/{w}"' for w in wheels)
    return f'''schema_version = "1.0.0"

id = "{EXTENSION_ID}"
version = "{version}"
name = "blendsynth"
tagline = "New blendshape characters from a library of earlier ones"
maintainer = "{maintainer()}"
type = "add-on"
blender_version_min = "{BLENDER_VERSION_MIN}"
blender_version_max = "{BLENDER_VERSION_MAX}"
license = ["SPDX:{license_expression}"]
platforms = ["{platform}"]
wheels = [
{quoted},
]

[permissions]
files = "{FILES_PERMISSION}"
'''


#: the extension's own module: Blender imports it as bl_ext.<repo>.blendsynth
INIT = '''"""blendsynth (generated by `blendsynth blender-extension`): the add-on is blendsynth.hosts.blender.addon,
in the blendsynth wheel beside this file; this module hands Blender its register and unregister."""


def register():
    from blendsynth.hosts.blender import addon

    addon.register()


def unregister():
    from blendsynth.hosts.blender import addon

    addon.unregister()
'''


def _writable_zip(output_dir: str, name: str) -> tuple[str, str]:
    """(the zip's path in ``output_dir``, its temporary name there, created empty): the folder made
    if need be and shown writable before any wheel is packed. An OutputError when it cannot be."""
    path = os.path.join(output_dir, name)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        os.makedirs(output_dir, exist_ok=True)
        _remove_stale(output_dir, name)
        open(tmp, "xb").close()
    except OSError as e:
        why = e.strerror or type(e).__name__
        raise OutputError(f"{output_dir}: cannot write the extension zip there ({why}); choose a folder you can write to") from None
    return path, tmp


def _remove_stale(output_dir: str, name: str) -> None:
    """The temporary zips ``NAME.tmp<pid>`` in ``output_dir`` that a build killed midway left there
    (its process is gone) removed; a running build's is left alone."""
    for entry in os.scandir(output_dir):
        found = re.fullmatch(re.escape(name) + r"\.tmp(\d+)", entry.name)
        if found is None or not entry.is_file(follow_symlinks=False) or _running(int(found[1])):
            continue
        os.unlink(entry.path)


def _running(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine (on Windows, where ``os.kill`` would end it, always taken as running)."""
    if os.name == "nt":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's (or not a pid this system has): never taken for gone
    return True


def build_extension(output_dir: str) -> str:
    """Write ``blendsynth-<version>-<platform>.zip`` into ``output_dir`` (created if need be),
    whole or not at all; returns its path."""
    if sys.version_info[:2] != BLENDER_PYTHON:
        want = ".".join(map(str, BLENDER_PYTHON))
        raise InputError(
            f"this is Python {sys.version_info.major}.{sys.version_info.minor}, but Blender 4.2 to 4.5 run Python {want}, "
            f"and the extension carries this Python's compiled wheels; run blendsynth blender-extension from a Python {want}"
        )
    platform = blender_platform()
    dists = runtime_distributions()
    own = dists[0]
    path, tmp = _writable_zip(output_dir, f"{EXTENSION_ID}-{own.version}-{platform}.zip")
    try:
        wheels = [pack_wheel(d) for d in dists]
        licence = next((own.metadata[k] for k in ("License-Expression", "License") if own.metadata[k]), "LicenseRef-Proprietary")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as z:  # wheels are zips already
            z.writestr("blender_manifest.toml", manifest(own.version, licence, [w.filename for w in wheels], platform))
            z.writestr("__init__.py", INIT)
            for w in wheels:
                z.writestr(f"wheels/{w.filename}", w.data)
        os.replace(tmp, path)
    except OSError as e:  # the disk filled, the folder went away or became read-only while writing
        raise OutputError(f"{output_dir}: could not write the extension zip ({e.strerror or e}); nothing was written") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
