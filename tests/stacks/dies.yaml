name: dies
nodes:
  - name: contract_peer
    command: [python, tests/nodes/contract_peer.py]
    namespace: contract
    ready: {services: [/contract/predict]}
  - name: quitter
    command: [python, -c, "import sys, time; time.sleep(3); print('quitter: giving up'); sys.exit(3)"]
