"""Compile untrusted MJCF text safely and canonically.

Uploaded XML is never allowed to reach the file system: `<include>` and `file=` references must be served
from the `assets` mapping the caller passes (the suite passes dm_control's shared assets; uploads pass none).
The canonical form is the XML that MuJoCo writes back from the parsed spec (without comments), so
whitespace, comments, attribute order and defaults classes do not change an embodiment's id.
"""

import hashlib
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import mujoco

from metacontroller.model.errors import InvalidMJCFError

MAX_MJCF_BYTES = 1 << 20
"""Largest MJCF text accepted (1 MiB): robots are a few kB; this bounds parse and compile time."""
MAX_MODEL_BYTES = 64 << 20
"""Largest compiled model accepted (MjModel's buffer): the suite's robots take ~12 MB, nearly all of it
dm_control's skybox and floor textures. The server compiles a robot again for every session."""
MAX_ARENA_BYTES = 256 << 20
"""Largest simulation arena (`<size memory>`) accepted: the suite's robots ask for at most 14 MB."""


def _check_well_formed(xml: str, assets: Mapping[str, bytes]) -> None:
    size = len(xml.encode())
    if size > MAX_MJCF_BYTES:
        raise InvalidMJCFError(f"MJCF is {size} bytes; the limit is {MAX_MJCF_BYTES} bytes")
    if "<!DOCTYPE" in xml or "<!ENTITY" in xml:
        raise InvalidMJCFError("MJCF must not contain a DOCTYPE or ENTITY declaration")
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise InvalidMJCFError(f"MJCF is not well-formed XML: {e}") from None
    if root.tag != "mujoco":
        raise InvalidMJCFError(f"MJCF root element must be <mujoco>, got <{root.tag}>")
    for element in root.iter():
        reference = element.get("file")
        if reference is not None and reference not in assets and reference.lstrip("./") not in assets:
            raise InvalidMJCFError(
                f"<{element.tag} file={reference!r}> refers to a file that was not uploaded with the MJCF"
            )


def _without_comments(xml: str) -> str:
    # MuJoCo's writer keeps comments; ElementTree drops them. MJCF carries no text content, so all
    # whitespace is re-laid out uniformly.
    root = ET.fromstring(xml)
    for element in root.iter():
        element.text = element.tail = None
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def compile_mjcf(xml: str | bytes, assets: Mapping[str, bytes] | None = None) -> tuple[str, mujoco.MjModel]:
    """Validate and compile MJCF; return (canonical XML, model). Raises InvalidMJCFError."""
    if isinstance(xml, bytes):
        try:
            xml = xml.decode()
        except UnicodeDecodeError as e:
            raise InvalidMJCFError(f"MJCF is not UTF-8 text: {e}") from None
    files = dict(assets or {})
    _check_well_formed(xml, files)
    try:
        with warnings.catch_warnings():
            # dm_control's cheetah still uses a deprecated compiler attribute; it is harmless.
            warnings.filterwarnings("ignore", message=".*settotalmass.*")
            spec = mujoco.MjSpec.from_string(xml, include=files)
            canonical = _without_comments(spec.to_xml())
        model = mujoco.MjModel.from_xml_string(canonical)
    except ValueError as e:
        raise InvalidMJCFError(f"MuJoCo rejected the MJCF: {str(e).strip()}") from None
    if model.nbuffer > MAX_MODEL_BYTES:
        raise InvalidMJCFError(f"MJCF compiles to a model of {model.nbuffer / 2**20:.0f} MiB; the limit is "
                               f"{MAX_MODEL_BYTES >> 20} MiB (large textures or height fields?)")  # fmt: skip
    if model.narena > MAX_ARENA_BYTES:
        raise InvalidMJCFError(f"<size memory> asks for {model.narena / 2**20:.0f} MiB; the limit is "
                               f"{MAX_ARENA_BYTES >> 20} MiB")  # fmt: skip
    return canonical, model


def content_id(canonical_xml: str, extras_dim: int = 0) -> str:
    """Stable embodiment id: a hash of the canonical XML and the extras size (which adds a token)."""
    return "emb-" + hashlib.sha256(f"{canonical_xml}\0extras={extras_dim}".encode()).hexdigest()[:16]
