hwfet:
  kind: cycle
  cycle: hwfet
