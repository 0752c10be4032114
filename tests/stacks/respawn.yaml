name: respawn
nodes:
  - name: flaky
    command: [python, -c, "import time; print('flaky up'); time.sleep(0.5); raise SystemExit(4)"]
    respawn: true
    respawn_delay: 0.2
    max_respawns: 2
