"""Every contract type crosses between two processes over DDS: a topic, the three services, and
both actions with feedback, cancel and a rejected goal."""
import threading
import time

import pytest
from mde_core.ros_runtime import wait_until_service_answers
from panda_bridge.client import result_of as wait

from mdecli.launcher import NodeSpec

pytestmark = pytest.mark.graph

PEER = NodeSpec(name='contract_peer', command=['python', 'tests/nodes/contract_peer.py'], namespace='contract',
                services=['/contract/predict', '/contract/estimate', '/contract/reset'],
                actions=['/contract/execute', '/contract/plan'])


@pytest.fixture
def peer(launch):
    return launch([PEER])


def test_topic_and_services(peer, ros_node):
    from mde_interfaces.msg import SkillCall, Transition, WorldState
    from mde_interfaces.srv import EstimateDeviation, PredictTransitions, ResetScene

    got = []
    seen = threading.Event()
    ros_node.create_subscription(Transition, '/contract/transitions', lambda m: (got.append(m), seen.set()), 10)
    assert seen.wait(10.0), 'no Transition arrived'
    assert got[0].episode_id == 'peer' and list(got[0].skill.params) == [0.1, 0.2, 0.3, 0.4]
    assert got[0].next_state.objects[0].name == 'rod_0'

    predict = ros_node.create_client(PredictTransitions, '/contract/predict')
    assert wait_until_service_answers(predict, PredictTransitions.Request(), 30.0)
    req = PredictTransitions.Request()
    req.states = [WorldState(gripper_width=0.01 * i) for i in range(3)]
    req.skills = [SkillCall(skill='pick', params=[1.0] * 4), SkillCall(skill='open_drawer', params=[1.0] * 5),
                  SkillCall(skill='pick', params=[])]
    res = wait(predict.call_async(req))
    assert res.success
    assert [s.gripper_width for s in res.next_states] == pytest.approx([0.0, 0.01, 0.02])
    assert list(res.costs) == [4.0, 5.0, 0.0] and list(res.applicable) == [True, False, True]
    req.skills = req.skills[:2]
    res = wait(predict.call_async(req))
    assert not res.success and '3 states but 2 skills' in res.message

    estimate = ros_node.create_client(EstimateDeviation, '/contract/estimate')
    assert wait_until_service_answers(estimate, EstimateDeviation.Request(), 30.0)
    res = wait(estimate.call_async(EstimateDeviation.Request(model='simulator', skills=[SkillCall(params=[0.5, 0.25])])))
    assert res.success and res.message == 'simulator' and list(res.deviations) == [0.75]

    reset = ros_node.create_client(ResetScene, '/contract/reset')
    assert wait_until_service_answers(reset, ResetScene.Request(), 30.0)
    res = wait(reset.call_async(ResetScene.Request(task='rod_in_box', seed=7)))
    assert res.success and res.message == 'rod_in_box' and res.true_state.gripper_width == 7.0


def test_actions_feedback_cancel_reject(peer, ros_node):
    from action_msgs.msg import GoalStatus
    from mde_core.ros_runtime import ActionClient
    from mde_interfaces.action import ExecuteSkill, PlanTask
    from mde_interfaces.msg import SkillCall

    client = ActionClient(ros_node, ExecuteSkill, '/contract/execute')
    assert client.wait_until_answering(timeout_sec=10.0)

    feedback = []
    handle = wait(client.send_goal_async(ExecuteSkill.Goal(skill=SkillCall(skill='pick', params=[4.0])),
                                         feedback_callback=lambda f: feedback.append(f.feedback)))
    assert handle.accepted
    result = wait(handle.get_result_async())
    assert result.status == GoalStatus.STATUS_SUCCEEDED and result.result.success
    assert [f.phase for f in feedback] == ['step0', 'step1', 'step2', 'step3']
    assert feedback[-1].progress == pytest.approx(1.0)

    handle = wait(client.send_goal_async(ExecuteSkill.Goal(skill=SkillCall(skill='pick', params=[200.0]))))
    time.sleep(0.2)
    cancel = wait(handle.cancel_goal_async())
    assert len(cancel.goals_canceling) == 1
    result = wait(handle.get_result_async())
    assert result.status == GoalStatus.STATUS_CANCELED and result.result.canceled

    handle = wait(client.send_goal_async(ExecuteSkill.Goal(skill=SkillCall(skill='reject_me'))))
    assert not handle.accepted

    plan = ActionClient(ros_node, PlanTask, '/contract/plan')
    assert plan.wait_until_answering(timeout_sec=10.0)
    fb = []
    handle = wait(plan.send_goal_async(PlanTask.Goal(task='rod_in_box', models=['a', 'b']),
                                       feedback_callback=lambda f: fb.append(f.feedback)))
    result = wait(handle.get_result_async()).result
    assert result.plan_found and result.message == 'rod_in_box' and list(result.model_names) == ['a', 'b']
    assert fb, 'no PlanTask feedback arrived'
    assert all(f.phase == 'planning' and list(f.model_evaluations) == [1, 2] for f in fb)
