nedc:
  kind: cycle
  cycle: nedc
