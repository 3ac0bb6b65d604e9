# Design points for mode=simulate: the paper's default design and its chosen optimum.
points:
  - {label: paper_default, ns: 80, np: 5, emf: 1.0, rg: 6.0}
  - {label: paper_optimum, ns: 80, np: 4, emf: 0.251, rg: 6.1}
