"""A peer node for the cross-process smoke test: offers every contract type.

Publishes Transition messages, answers PredictTransitions / EstimateDeviation / ResetScene with
values derived from the request (so the test can check what crossed), and serves ExecuteSkill and
PlanTask actions with feedback and cancel.
"""
import time

import rclpy
from mde_interfaces.action import ExecuteSkill, PlanTask
from mde_interfaces.msg import ObjectState, Transition
from mde_interfaces.srv import EstimateDeviation, PredictTransitions, ResetScene
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node


class ContractPeer(Node):
    def __init__(self):
        super().__init__('contract_peer')
        group = ReentrantCallbackGroup()
        self.pub = self.create_publisher(Transition, 'transitions', 10)
        self.count = 0
        self.create_timer(0.1, self.publish, callback_group=group)
        self.create_service(PredictTransitions, 'predict', self.predict, callback_group=group)
        self.create_service(EstimateDeviation, 'estimate', self.estimate, callback_group=group)
        self.create_service(ResetScene, 'reset', self.reset, callback_group=group)
        ActionServer(self, ExecuteSkill, 'execute', self.execute, callback_group=group,
                     goal_callback=self.check_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT)
        ActionServer(self, PlanTask, 'plan', self.plan, callback_group=group,
                     cancel_callback=lambda _g: CancelResponse.ACCEPT)

    def publish(self):
        msg = Transition()
        msg.step = self.count
        msg.episode_id = 'peer'
        msg.skill.skill = 'pick'
        msg.skill.params = [0.1, 0.2, 0.3, 0.4]
        msg.next_state.objects = [ObjectState(name='rod_0', kind='rod')]
        self.pub.publish(msg)
        self.count += 1

    def predict(self, req, res):
        if len(req.states) != len(req.skills):
            res.success, res.message = False, f'{len(req.states)} states but {len(req.skills)} skills'
            return res
        res.success = True
        res.next_states = list(req.states)
        res.costs = [float(len(s.params)) for s in req.skills]
        res.applicable = [s.skill == 'pick' for s in req.skills]
        return res

    def estimate(self, req, res):
        res.success = True
        res.message = req.model
        res.deviations = [float(sum(s.params)) for s in req.skills]
        return res

    def reset(self, req, res):
        res.success = True
        res.message = req.task
        res.true_state.gripper_width = float(req.seed)
        return res

    def check_goal(self, goal):
        return GoalResponse.REJECT if goal.skill.skill == 'reject_me' else GoalResponse.ACCEPT

    def execute(self, handle):
        steps = int(handle.request.skill.params[0]) if handle.request.skill.params else 5
        for i in range(steps):
            if handle.is_cancel_requested:
                handle.canceled()
                return ExecuteSkill.Result(success=False, message='canceled', canceled=True)
            handle.publish_feedback(ExecuteSkill.Feedback(phase=f'step{i}', progress=(i + 1) / steps))
            time.sleep(0.05)
        handle.succeed()
        return ExecuteSkill.Result(success=True, message='done', duration_s=0.05 * steps)

    def plan(self, handle):
        # Progress several times over the search, as the planner does: a client that has just
        # found the server may not yet be known to the feedback's writer (discovery runs on each
        # side on its own), and feedback, volatile, is not kept for a reader that comes late.
        for _ in range(5):
            handle.publish_feedback(PlanTask.Feedback(phase='planning', expansions=3, model_evaluations=[1, 2]))
            time.sleep(0.05)
        handle.succeed()
        return PlanTask.Result(plan_found=True, message=handle.request.task, model_names=list(handle.request.models),
                               model_evaluations=[1, 2], expansions=3)


def main():
    rclpy.init()
    node = ContractPeer()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
