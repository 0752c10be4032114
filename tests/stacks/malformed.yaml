name: broken
nodes:
  - name: a
    command: [python
  - oops: {
