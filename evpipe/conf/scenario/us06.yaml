us06:
  kind: cycle
  cycle: us06
