"""Says which domain it got, with a participant on it while it runs."""
import os


def test_on_its_domain(ros_node):
    assert ros_node.context.get_domain_id() == int(os.environ['ROS_DOMAIN_ID'])
    print('DOMAIN', os.environ['ROS_DOMAIN_ID'])
