name: unknown_exe
nodes:
  - name: ghost
    package: panda_bridge
    executable: no_such_node
