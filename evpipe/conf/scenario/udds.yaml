udds:
  kind: cycle
  cycle: udds
