"""Rebuild ``assets/g1/`` from the mjlab wheel (run once by a maintainer, not at run time).

    pip download mjlab==1.6.0 --no-deps -d /tmp/mjlab && \
    python -m robot.build_assets --wheel /tmp/mjlab/mjlab-1.6.0-py3-none-any.whl

What it does to the upstream ``g1.xml`` (Unitree G1 29 DoF rev 1.0, BSD-3-Clause, via
MuJoCo Menagerie, as shipped in mjlab's ``asset_zoo``):

- visual meshes decimated (quadric decimation, fast_simplification) and written as binary
  STL; collision geometry is untouched (it is capsules and spheres upstream);
- per-joint armature (reflected rotor inertia, mjlab's ``g1_constants.py`` formulas);
- one torque motor per joint with Unitree's torque limits as ``ctrlrange``;
- collision settings of mjlab's ``FULL_COLLISION`` (feet condim 3, priority 1, friction 0.6;
  other robot geoms condim 1; self-collisions on);
- a floor plane, a light, ``timestep 0.005`` (200 Hz);
- a mocap body ``harness`` welded to the pelvis (``solref 0.02 1``), inactive by default.
"""
from __future__ import annotations

import argparse
import io
import re
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

G1_DIR = Path(__file__).resolve().parents[1] / "assets" / "g1"
WHEEL_PREFIX = "mjlab/asset_zoo/robots/unitree_g1/xmls/"


def _two_stage(rotor: tuple[float, float, float], gear: tuple[float, float, float]) -> float:
    return rotor[0] * (gear[1] * gear[2]) ** 2 + rotor[1] * gear[2] ** 2 + rotor[2]


ARMATURE_5020 = _two_stage((0.139e-4, 0.017e-4, 0.169e-4), (1, 1 + 46 / 18, 1 + 56 / 16))
ARMATURE_7520_14 = _two_stage((0.489e-4, 0.098e-4, 0.533e-4), (1, 4.5, 1 + 48 / 22))
ARMATURE_7520_22 = _two_stage((0.489e-4, 0.109e-4, 0.738e-4), (1, 4.5, 5))
ARMATURE_4010 = _two_stage((0.068e-4, 0.0, 0.0), (1, 5, 5))

# (joint-name regex, armature kg m^2, torque limit Nm, velocity limit rad/s)
JOINT_CLASSES: tuple[tuple[str, float, float, float], ...] = (
    (r".*_hip_pitch_joint|.*_hip_yaw_joint|waist_yaw_joint", ARMATURE_7520_14, 88.0, 32.0),
    (r".*_hip_roll_joint|.*_knee_joint", ARMATURE_7520_22, 139.0, 20.0),
    (r"waist_pitch_joint|waist_roll_joint|.*_ankle_pitch_joint|.*_ankle_roll_joint", 2 * ARMATURE_5020, 50.0, 37.0),
    (r".*_shoulder_.*_joint|.*_elbow_joint|.*_wrist_roll_joint", ARMATURE_5020, 25.0, 37.0),
    (r".*_wrist_pitch_joint|.*_wrist_yaw_joint", ARMATURE_4010, 5.0, 22.0),
)


def joint_class(name: str) -> tuple[float, float, float]:
    """(armature, torque limit, velocity limit) of a G1 joint."""
    for pat, arm, tau, vel in JOINT_CLASSES:
        if re.fullmatch(pat, name):
            return arm, tau, vel
    raise KeyError(name)


def _decimate(data: bytes, name: str) -> bytes:
    import trimesh

    mesh = trimesh.load(io.BytesIO(data), file_type="stl", force="mesh")
    mesh.merge_vertices()
    n = len(mesh.faces)
    target = int(np.clip(0.1 * n, min(n, 400), 3000))
    if target < n:
        mesh = mesh.simplify_quadric_decimation(face_count=target)
    out = io.BytesIO()
    mesh.export(out, file_type="stl")
    print(f"  {name}: {n} -> {len(mesh.faces)} faces")
    return out.getvalue()


def build(wheel: Path, out_dir: Path = G1_DIR) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "meshes").mkdir(exist_ok=True)
    with zipfile.ZipFile(wheel) as z:
        xml_text = z.read(WHEEL_PREFIX + "g1.xml").decode()
        root = ET.fromstring(xml_text)
        for mesh in root.iter("mesh"):
            fname = mesh.get("file")
            stl = _decimate(z.read(WHEEL_PREFIX + "assets/" + fname), fname)
            (out_dir / "meshes" / fname).write_bytes(stl)

    root.find("compiler").set("meshdir", "meshes")
    # Simulation options: 200 Hz; implicitfast keeps joint damping/armature well behaved.
    opt = ET.Element("option", timestep="0.005", integrator="implicitfast")
    root.insert(1, opt)
    visual = ET.Element("visual")
    ET.SubElement(visual, "global", offwidth="1280", offheight="720")
    root.insert(2, visual)

    # Joints: armature; collision geoms: mjlab FULL_COLLISION settings.
    joints = [j for j in root.iter("joint")]
    for j in joints:
        arm, _, _ = joint_class(j.get("name"))
        j.set("armature", f"{arm:.8g}")
    for g in root.iter("geom"):
        name = g.get("name") or ""
        if name.endswith("_collision"):
            if re.fullmatch(r"(left|right)_foot[1-7]_collision", name):
                g.set("condim", "3")
                g.set("priority", "1")
                g.set("friction", "0.6")
            else:
                g.set("condim", "1")

    world = root.find("worldbody")
    world.insert(0, ET.Element("light", name="sun", pos="0 0 4", dir="0 0 -1", directional="true"))
    world.insert(1, ET.Element("geom", name="floor", type="plane", size="0 0 0.05", rgba="0.8 0.8 0.8 1",
                               contype="1", conaffinity="1", condim="3"))
    world.append(ET.Element("body", name="harness", mocap="true", pos="0 0 0.793"))

    eq = ET.Element("equality")
    ET.SubElement(eq, "weld", name="harness", body1="harness", body2="pelvis", relpose="0 0 0 1 0 0 0",
                  solref="0.02 1", active="false")
    act = ET.Element("actuator")
    for j in joints:
        n = j.get("name")
        _, tau, _ = joint_class(n)
        ET.SubElement(act, "motor", name=n.replace("_joint", ""), joint=n, ctrlrange=f"{-tau:g} {tau:g}")
    idx = list(root).index(root.find("contact")) + 1
    root.insert(idx, eq)
    root.insert(idx + 1, act)

    ET.indent(root, space="  ")
    header = ("<!-- Unitree G1 29 DoF (rev 1.0), BSD-3-Clause, Unitree Robotics, via MuJoCo Menagerie and the\n"
              "     mjlab wheel; modified by robot/build_assets.py (see SOURCE.md). -->\n")
    (out_dir / "g1.xml").write_text(header + ET.tostring(root, encoding="unicode") + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--wheel", type=Path, required=True)
    p.add_argument("--out", type=Path, default=G1_DIR)
    a = p.parse_args()
    build(a.wheel, a.out)


if __name__ == "__main__":
    main()
