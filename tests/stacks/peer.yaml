name: peer
nodes:
  - name: contract_peer
    command: [python, tests/nodes/contract_peer.py]
    namespace: contract
    ready:
      services: [/contract/predict, /contract/estimate, /contract/reset]
      actions: [/contract/execute, /contract/plan]
      topics: [/contract/transitions]
  - name: second_peer
    command: [python, tests/nodes/contract_peer.py]
    namespace: other
    ready:
      services: [/other/predict]
