/**:
  ros__parameters:
    host: 127.0.0.1        # localhost only; 0.0.0.0 serves every interface (mind who can reach it)
    port: 8765             # ws://127.0.0.1:8765; 0: a free port, logged at start
    exclude_topics: [/parameter_events, /rosout]
    discovery_period_s: 2.0   # how often new topics are looked for
