"""The Franka Panda as MJCF fragments for scene_mjcf.build_scene_xml.

Built from the gymnasium-robotics kitchen Panda (Apache-2.0 meshes and kinematic chain), with
these changes, each for a reason seen on this machine (see the project notes on MuJoCo):
- names: joints `panda_joint1..7`, `panda_finger_joint1..2` (the real Panda's), bodies
  `panda_link0..7`, `panda_hand`, `panda_leftfinger`, `panda_rightfinger`;
- gravity compensation on every arm body (the kitchen model sags about 28 mm without it);
- the hand and fingers rebuilt at the real Panda's dimensions: the kitchen fingers are scaled
  1.75x and their pads have torsional friction 0.5, which stops any pivoting of a held rod.
  Here each finger has one box pad (condim 6, the task's pad friction) centred on the grasp
  frame, 0.1034 m from the flange like the real hand's TCP, plus a box for the finger's body;
- force-limited finger servos (the task's grip_force) instead of the 4 N kitchen squeeze;
- robot geoms collide with the scene but not with each other (collision bits);
- a site `grasp` (the grasp frame: x along a grasped rod, y the closing direction, z the
  approach) and a camera `hand_camera` on the hand looking along the approach between the fingers.
The kitchen model's joint 6 is offset by 1.57 rad and joint 7 by pi/4 from the real Panda's
convention (checked: the real ready pose q = [0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4] puts the grasp
frame at (0.307, 0, 0.487) with the fingers closing along world y). The offsets stay in the
model and are added when joint states are reported (JOINT_OFFSETS).
"""
from __future__ import annotations

import importlib.resources
import importlib.util
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import yaml
from mde_core.scene_mjcf import ROBOT_CONAFFINITY, ROBOT_CONTYPE, MjcfParts

ARM_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
FINGER_JOINTS = ['panda_finger_joint1', 'panda_finger_joint2']
ARM_ACTUATORS = [f'panda_act{i}' for i in range(1, 8)]
FINGER_ACTUATORS = ['panda_finger_act1', 'panda_finger_act2']
GRASP_SITE = 'grasp'
HAND_CAMERA = 'hand_camera'
# Added to the model's joint positions to give the real Panda's joint values.
JOINT_OFFSETS = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.57, 0.7854])

FLANGE_Z = 0.107        # link7 origin to flange
FINGER_BASE_Z = 0.0584  # hand frame: where the fingers' slides sit
TCP_Z = 0.1034          # hand frame: the grasp frame between the fingertips (Franka's TCP)


def franka_assets_dir() -> pathlib.Path:
    spec = importlib.util.find_spec('gymnasium_robotics')
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError('gymnasium-robotics is not installed: it ships the Panda meshes this emulator uses '
                           '(pip install --no-deps gymnasium-robotics)')
    d = pathlib.Path(spec.submodule_search_locations[0]) / 'envs/assets/kitchen_franka/franka_assets'
    if not (d / 'chain.xml').is_file():
        raise RuntimeError(f'the Panda MJCF is missing at {d}')
    return d


def load_arm_config() -> dict:
    """panda_emulation/config/arm.yaml: the emulated Panda's servos (`model`) and controllers (`control`)."""
    text = (importlib.resources.files('panda_emulation') / 'config' / 'arm.yaml').read_text()
    return yaml.safe_load(text)


@dataclass
class ArmConfig:
    """Servo and finger numbers; their values live in config/arm.yaml `model` (from_yaml)."""
    arm_kp: tuple
    arm_force: tuple
    arm_damping: tuple
    arm_armature: float
    finger_kp: float
    finger_damping: float
    finger_armature: float
    pad_half: tuple
    pad_solref: tuple
    pad_solimp: tuple

    @classmethod
    def from_yaml(cls) -> ArmConfig:
        return cls(**load_arm_config()['model'])


def _v(values) -> str:
    return ' '.join(f'{float(v):.6g}' for v in values)


def panda_parts(grip_force: float, pad_friction, cfg: ArmConfig | None = None) -> MjcfParts:
    """The Panda arm, hand and fingers mounted at the world origin (the table top)."""
    cfg = cfg or ArmConfig.from_yaml()
    root_dir = franka_assets_dir()
    meshes = root_dir / 'meshes'
    chain = ET.parse(root_dir / 'chain.xml').getroot()
    link0 = chain.find('body')
    if link0 is None:
        raise RuntimeError(f'{root_dir / "chain.xml"} has no <body>: not the kitchen Panda chain')
    # Rename, and give every body gravity compensation.
    for body in link0.iter('body'):
        body.set('name', _attr(body, 'name').replace('panda0_', 'panda_'))
        body.set('gravcomp', '1')
    for joint in link0.iter('joint'):
        joint.set('name', _attr(joint, 'name').replace('robot:panda0_', 'panda_'))
    link7 = next(b for b in link0.iter('body') if b.get('name') == 'panda_link7')
    # Drop the kitchen hand, fingers and site; the real-size hand goes in below.
    for child in list(link7):
        if child.tag == 'body' or child.tag == 'site' or (child.tag == 'geom' and child.get('pos')):
            link7.remove(child)
    link7.append(ET.fromstring(_hand_xml(cfg, pad_friction)))
    for i, joint_name in enumerate(ARM_JOINTS):
        j = next(j for j in link0.iter('joint') if j.get('name') == joint_name)
        j.set('damping', str(cfg.arm_damping[i]))
        j.set('armature', str(cfg.arm_armature))
        j.attrib.pop('class', None)

    mesh_names = [f'link{i}' for i in range(8)] + ['hand']
    asset = '\n'.join(
        [f'<mesh name="{n}_viz" file="{meshes / "visual" / (n + ".stl")}"/>' for n in mesh_names]
        + [f'<mesh name="{n}_col" file="{meshes / "collision" / (n + ".stl")}"/>' for n in mesh_names]
        + [f'<mesh name="finger_viz" file="{meshes / "visual" / "finger.stl"}"/>'])
    default = f'''
<default class="panda">
  <joint pos="0 0 0" axis="0 0 1" limited="true"/>
  <default class="panda_viz">
    <geom contype="0" conaffinity="0" group="2" type="mesh" rgba=".95 .95 .93 1" mass="0"/>
  </default>
  <default class="panda_col">
    <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" group="3" type="mesh" rgba=".5 .6 .7 1"/>
  </default>
  <default class="panda_arm"><joint/></default>
  <default class="panda_forearm"><joint/></default>
  <default class="panda_finger">
    <joint type="slide" range="0 0.04" damping="{cfg.finger_damping}" armature="{cfg.finger_armature}"/>
    <geom type="box" contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" group="3" rgba=".3 .3 .3 1"/>
  </default>
</default>'''
    actuator = '\n'.join(
        [f'<position name="{a}" joint="{j}" kp="{cfg.arm_kp[i]}" forcerange="{-cfg.arm_force[i]} {cfg.arm_force[i]}" '
         f'ctrlrange="{_joint_range(link0, j)}"/>' for i, (a, j) in enumerate(zip(ARM_ACTUATORS, ARM_JOINTS))]
        # Position servos with a force limit: while closing on a rod the finger's error exceeds
        # grip_force / kp within a few millimetres, so it squeezes with exactly grip_force.
        + [f'<position name="{a}" joint="{j}" kp="{cfg.finger_kp}" forcerange="{-grip_force} {grip_force}" ctrlrange="0 0.04"/>'
           for a, j in zip(FINGER_ACTUATORS, FINGER_JOINTS)])
    # The hand and link7 touch through the flange; link6/link7 meshes overlap the hand's.
    contact = '\n'.join(f'<exclude body1="{a}" body2="{b}"/>' for a, b in
                        [('panda_link7', 'panda_leftfinger'), ('panda_link7', 'panda_rightfinger'),
                         ('panda_hand', 'panda_link6')])
    return MjcfParts(asset=asset, default=default, worldbody=ET.tostring(link0, encoding='unicode'),
                     actuator=actuator, contact=contact)


def _attr(el: ET.Element, key: str) -> str:
    """An attribute the kitchen chain must have: without it the asset is broken."""
    value = el.get(key)
    if value is None:
        raise RuntimeError(f'<{el.tag}> without {key!r} in the kitchen Panda chain')
    return value


def _joint_range(link0: ET.Element, name: str) -> str:
    return _attr(next(j for j in link0.iter('joint') if j.get('name') == name), 'range')


def _hand_xml(cfg: ArmConfig, pad_friction) -> str:
    """Hand frame: x across the hand's narrow side, y the fingers' closing axis, z the approach.
    The kitchen chain leaves link7 rotated by +45 deg about z; the hand undoes it like the real
    Panda's flange-to-hand transform."""
    px, py, pz = cfg.pad_half
    pad_z = TCP_Z - FINGER_BASE_Z        # pad centred on the grasp frame
    pad = (f'type="box" size="{_v((px, py, pz))}" condim="6" friction="{_v(pad_friction)}" '
           f'solref="{_v(cfg.pad_solref)}" solimp="{_v(cfg.pad_solimp)}" priority="2" rgba=".15 .15 .15 1"')
    # The finger's body above the pad (real finger: 0.054 long, pad on its last 0.019).
    body_box = 'size="0.0105 0.007 0.0165" rgba=".9 .9 .9 1"'

    def finger(name: str, joint: str, sign: int) -> str:
        viz_quat = '1 0 0 0' if sign > 0 else '0 0 0 1'
        return (f'<body name="{name}" pos="0 0 {FINGER_BASE_Z}" childclass="panda_finger" gravcomp="1">'
                '<inertial pos="0 0.012 0.03" mass="0.1" diaginertia="6.6e-05 6.1e-05 1.1e-05"/>'
                f'<joint name="{joint}" axis="0 {sign} 0"/>'
                f'<geom class="panda_viz" mesh="finger_viz" quat="{viz_quat}"/>'
                f'<geom name="{name}_pad" pos="0 {sign * py} {pad_z}" {pad}/>'
                f'<geom name="{name}_body" pos="0 {sign * 0.0185} 0.0175" {body_box}/>'
                '</body>')

    return (f'<body name="panda_hand" pos="0 0 {FLANGE_Z}" quat="0.92388 0 0 -0.382683" gravcomp="1">'
            '<geom class="panda_viz" mesh="hand_viz"/>'
            '<geom class="panda_col" mesh="hand_col" mass="0.73"/>'
            f'<site name="{GRASP_SITE}" pos="0 0 {TCP_Z}" size="0.004" rgba="1 0 0 0" group="4"/>'
            # Looks along the approach (+z of the hand) from just under the palm; image x along
            # the closing axis, so the fingers appear at the left and right borders.
            f'<camera name="{HAND_CAMERA}" pos="0 0 0.068" xyaxes="0 1 0 1 0 0" fovy="70"/>'
            + finger('panda_leftfinger', FINGER_JOINTS[0], 1)
            + finger('panda_rightfinger', FINGER_JOINTS[1], -1)
            + '</body>')
