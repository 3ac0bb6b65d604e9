wltc3b:
  kind: cycle
  cycle: wltc3b
