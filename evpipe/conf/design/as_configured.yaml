# One design point: the composed config itself, no design variable. The imported cars select it
# (their battery and motor have no ns, np or emf for the paper's points).
points:
  - {label: as_configured}
