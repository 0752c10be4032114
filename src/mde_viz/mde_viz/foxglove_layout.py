"""The Foxglove layout of this project (config/foxglove/mde_layout.json), built with foxglove-sdk's
typed layout classes so that its fields are the ones Foxglove reads:

- left, large: a 3D panel in `world`, following the grasp frame's world: the scene markers
  (/mde/scene: perceived objects, true-state ghosts, the plan coloured by model), the last search
  (/mde_planner/search), the frames (/tf, /tf_static) and a table-sized grid;
- right, top to bottom: the overhead camera image, the hand camera image (each with its camera
  info), the planner's feedback (/mde_planner/plan_task/_action/feedback) and the perceived world state.

    python -m mde_viz.foxglove_layout [OUT]                # rewrites the committed file
    python -m mde_viz.foxglove_layout --hardware [OUT]     # the real cell's (and the simulated lab's):
                                                           # the camera drivers' topics
"""
from __future__ import annotations

import pathlib
import sys

SCENE_TOPICS = ('/mde/scene', '/mde_planner/search')
CAMERAS = ('overhead_camera', 'hand_camera')
FEEDBACK = '/mde_planner/plan_task/_action/feedback'
STATE = '/perception/world_state'
# the cameras' image and camera_info topics: the emulated bridge's, or a RealSense driver's (hardware stack)
IMAGE_TOPICS = {False: ('image_raw', 'camera_info'), True: ('color/image_raw', 'color/camera_info')}
# ... under each camera's name, in realsense2_camera's default namespace on the hardware stack
CAMERA_PREFIX = {False: '', True: '/camera'}


def layout_json(hardware: bool = False) -> str:
    import foxglove.layouts as fl
    image, info = IMAGE_TOPICS[hardware]
    three_d = fl.ThreeDeePanel(
        title='scene, plan and search (world)',
        config=fl.ThreeDeeConfig(
            follow_tf='world',
            camera_state=fl.ThreeDeeCameraState(distance=1.6, perspective=True, phi=50.0, target=(0.5, 0.0, 0.0)),
            topics={t: fl.BaseRendererRosMarkerTopicSettings(visible=True) for t in SCENE_TOPICS},
            layers={'grid': fl.BaseRendererGridLayerSettings(frame_id='world', size=1.2, divisions=12,
                                                            position=(0.5, 0.0, 0.0))},
        ))
    pre = CAMERA_PREFIX[hardware]
    images = [fl.ImagePanel(title=f'{pre}/{cam}/{image}', config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic=f'{pre}/{cam}/{image}', calibration_topic=f'{pre}/{cam}/{info}'))) for cam in CAMERAS]
    feedback = fl.RawMessagesPanel(title="the planner's feedback", config=fl.RawMessagesConfig(topic_path=FEEDBACK))
    state = fl.RawMessagesPanel(title='perceived world state', config=fl.RawMessagesConfig(topic_path=STATE))
    right = fl.SplitContainer(direction='column', items=[fl.SplitItem(proportion=1, content=p)
                                                         for p in (*images, feedback, state)])
    layout = fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=right)]))
    return layout.to_json()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    hardware = '--hardware' in argv
    argv = [a for a in argv if a != '--hardware']
    default = 'config/foxglove/mde_layout_hardware.json' if hardware else 'config/foxglove/mde_layout.json'
    out = pathlib.Path(argv[0]) if argv else pathlib.Path(default)
    import json
    out.write_text(json.dumps(json.loads(layout_json(hardware)), indent=1) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
