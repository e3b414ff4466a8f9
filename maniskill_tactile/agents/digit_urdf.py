"""Derive the ``panda_digit`` URDF/SRDF from ManiSkill's installed ``panda_v2`` files (never a hand-copied file).

Changes to ``panda_v2.urdf``:
- every mesh path is made absolute (the derived file lives in a cache directory);
- on each finger the rubber-tip collision box (17.5 x 15.2 x 18.5 mm) is removed and the finger's visual mesh,
  which includes that tip, is replaced by boxes matching the remaining collision boxes;
- the (empty) ``panda_*finger_pad`` links get a DIGIT-sized gel box (20 mm wide x 26.7 mm tall x 5 mm,
  exactly the tactile image's footprint) whose outer
  face lies in the pad link's x-z plane (where the stock tip's face was), plus a housing box behind it that fills
  the rest of the old tip's depth. The pad keeps the tip's collision role, so grasps happen on the gel.
- the gel's *visual* box is recessed a little behind the collision surface: the tactile camera sits inside the gel
  and must not see the robot's own geometry in front of it (SAPIEN cannot hide visuals per camera on the GPU).
The SRDF gets the finger's disabled collision pairs repeated for the pad links.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from mani_skill import PACKAGE_ASSET_DIR

log = logging.getLogger(__name__)

SOURCE_URDF = Path(PACKAGE_ASSET_DIR) / "robots" / "panda" / "panda_v2.urdf"
DERIVATION_VERSION = "2"  # bump when the derivation below changes, so stale cache files are not reused

PAD_WIDTH = 0.020  # TACTO DIGIT gel: 20 mm wide (pad x)
PAD_HEIGHT = 0.080 / 3  # ... and 26.7 mm tall (pad z, along the finger): the 160-row image at the 1/6 mm pixels that
# span the width, so the tactile camera sees the whole gel face and nothing presses the gel where it cannot see
# (TACTO's 30 mm left a 1.7 mm fingertip strip unseen, on which thin objects lying flat printed nothing)
GEL_THICKNESS = 0.005
TIP_DEPTH = 0.0152  # depth of the stock rubber tip (pad y); the housing fills it behind the gel
GEL_VISUAL_RECESS = 0.0035  # visual gel face lies this far behind the collision face (> camera offset)
PAD_MASS = 0.01
RUBBER_TIP_SIZE = (17.5e-3, 15.2e-3, 18.5e-3)
FINGERS = {"panda_leftfinger": +1.0, "panda_rightfinger": -1.0}  # side sign: the pad body lies at sign * y > 0


def cache_dir() -> Path:
    """``$MST_CACHE_DIR``, else ``~/.cache/maniskill_tactile``, else a temp dir when home is read-only."""
    env = os.environ.get("MST_CACHE_DIR")
    candidates = [Path(env)] if env else []
    candidates += [Path.home() / ".cache" / "maniskill_tactile", Path(tempfile.gettempdir()) / "maniskill_tactile"]
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    raise OSError(f"no writable cache directory among {[str(c) for c in candidates]} (set MST_CACHE_DIR)")


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _box(parent: ET.Element, tag: str, xyz, size, material: str | None = None) -> None:
    el = ET.SubElement(parent, tag)
    ET.SubElement(el, "origin", rpy="0 0 0", xyz=_fmt(xyz))
    geom = ET.SubElement(el, "geometry")
    ET.SubElement(geom, "box", size=_fmt(size))
    if material is not None:
        ET.SubElement(el, "material", name=material)


def _is_rubber_tip(collision: ET.Element) -> bool:
    box = collision.find("geometry/box")
    if box is None:
        return False
    size = [float(v) for v in box.get("size").split()]
    return all(abs(a - b) < 1e-6 for a, b in zip(size, RUBBER_TIP_SIZE, strict=False))


def _derive_finger(link: ET.Element) -> None:
    tips = [c for c in link.findall("collision") if _is_rubber_tip(c)]
    if len(tips) != 1:
        raise ValueError(f"{SOURCE_URDF}: expected one rubber-tip collision box on {link.get('name')}, found {len(tips)}")
    link.remove(tips[0])
    for visual in link.findall("visual"):
        link.remove(visual)
    for collision in link.findall("collision"):
        visual = copy.deepcopy(collision)
        visual.tag = "visual"
        ET.SubElement(visual, "material", name="digit_frame")
        link.append(visual)


def _derive_pad(link: ET.Element, sign: float) -> None:
    gel_y = sign * GEL_THICKNESS / 2
    housing_depth = TIP_DEPTH - GEL_THICKNESS
    housing_y = sign * (GEL_THICKNESS + housing_depth / 2)
    _box(link, "collision", (0, gel_y, 0), (PAD_WIDTH, GEL_THICKNESS, PAD_HEIGHT))
    _box(link, "collision", (0, housing_y, 0), (PAD_WIDTH, housing_depth, PAD_HEIGHT))
    vis_thick = GEL_THICKNESS - GEL_VISUAL_RECESS
    _box(link, "visual", (0, sign * (GEL_VISUAL_RECESS + vis_thick / 2), 0), (PAD_WIDTH, vis_thick, PAD_HEIGHT), "digit_gel")
    _box(link, "visual", (0, housing_y, 0), (PAD_WIDTH, housing_depth, PAD_HEIGHT), "digit_frame")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", rpy="0 0 0", xyz=_fmt((0, housing_y, 0)))
    ET.SubElement(inertial, "mass", value=f"{PAD_MASS}")
    i = PAD_MASS / 12 * (PAD_WIDTH**2 + PAD_HEIGHT**2)
    ET.SubElement(inertial, "inertia", ixx=f"{i:.6g}", ixy="0", ixz="0", iyy=f"{i:.6g}", iyz="0", izz=f"{i:.6g}")


def derive_urdf(source_text: str, mesh_root: Path) -> str:
    """The ``panda_digit`` URDF text derived from ``panda_v2.urdf``'s text (see the module docstring)."""
    root = ET.fromstring(source_text)
    for mesh in root.iter("mesh"):
        mesh.set("filename", str((mesh_root / mesh.get("filename")).resolve()))
    for name, rgba in (("digit_gel", "0.15 0.15 0.17 1"), ("digit_frame", "0.82 0.82 0.84 1")):
        material = ET.SubElement(root, "material", name=name)
        ET.SubElement(material, "color", rgba=rgba)
    links = {link.get("name"): link for link in root.findall("link")}
    for finger, sign in FINGERS.items():
        if finger not in links or f"{finger}_pad" not in links:
            raise ValueError(f"{SOURCE_URDF}: links {finger} / {finger}_pad not found")
        _derive_finger(links[finger])
        _derive_pad(links[f"{finger}_pad"], sign)
    root.set("name", "panda_digit")
    return ET.tostring(root, encoding="unicode")


def derive_srdf(source_text: str) -> str:
    """The SRDF with every disabled pair of a finger repeated for its pad (plus finger-pad and pad-pad pairs)."""
    root = ET.fromstring(source_text)
    pairs = [(d.get("link1"), d.get("link2")) for d in root.findall("disable_collisions")]
    extra = set()
    for a, b in pairs:
        for finger in FINGERS:
            pad = f"{finger}_pad"
            if a == finger:
                extra.add((pad, b if b not in FINGERS else f"{b}_pad"))
                extra.add((pad, b))
            if b == finger:
                extra.add((a, pad))
    extra |= {(f, f"{f}_pad") for f in FINGERS}
    extra |= {("panda_hand", f"{f}_pad") for f in FINGERS}
    for a, b in sorted(extra - set(pairs)):
        ET.SubElement(root, "disable_collisions", link1=a, link2=b, reason="panda_digit")
    return ET.tostring(root, encoding="unicode")


def _write_atomic(path: Path, text: str) -> None:
    # several collection workers may build the file at once; os.replace makes the last writer win cleanly
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def panda_digit_urdf_path() -> Path:
    """Path of the derived URDF (its SRDF beside it), built once per source/version and cached by hash."""
    if not SOURCE_URDF.is_file():
        raise FileNotFoundError(f"ManiSkill's Panda URDF not found at {SOURCE_URDF}; is mani_skill installed?")
    urdf_src = SOURCE_URDF.read_text()
    srdf_src = SOURCE_URDF.with_suffix(".srdf").read_text()
    key = hashlib.sha1(
        (DERIVATION_VERSION + urdf_src + srdf_src + str(SOURCE_URDF.parent.resolve())).encode()
    ).hexdigest()[:12]
    out = cache_dir() / f"panda_digit_{key}.urdf"
    if not (out.is_file() and out.with_suffix(".srdf").is_file()):
        _write_atomic(out.with_suffix(".srdf"), derive_srdf(srdf_src))
        _write_atomic(out, derive_urdf(urdf_src, SOURCE_URDF.parent))
        log.info("wrote the derived panda_digit URDF to %s", out)
    return out
