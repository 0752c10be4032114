# A node that says which ROS domain it was started on, then exits: what the demo's nodes inherit.
name: says_domain
nodes:
  - name: says_domain
    command: [python, -c, "import os, sys; print('started on ROS_DOMAIN_ID', os.environ.get('ROS_DOMAIN_ID')); sys.exit(3)"]
    ready: {services: [/says_domain/never_offered]}
