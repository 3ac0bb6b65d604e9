site_name: evpipe
site_description: Preliminary design of electric vehicles - simulate, optimise, store, report
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
nav:
  - Home: index.md
  - Configuration: configuration.md
  - Model: model.md
  - The paper: paper.md
  - Driving cycles: cycles.md
  - Real vehicles: real_vehicles.md
  - Optimisation: optimisation.md
  - Decision rules and reports: reports.md
  - Robustness of the picks: robustness.md
  - Verification by the three-phase model: verification.md
  - Design of experiments and sensitivity: sensitivity.md
  - Reusing designs and comparing studies: reuse.md
  - A fair variant of the paper's problem: fair-problem.md
  - Results database: database.md
  - Calibration: calibration.md
  - Python API: python-api.md
  - Performance: performance.md
  - Scaling out: scaling.md
  - Output contract: output-contract.md
  - Project layout and tests: layout.md
  - Development history: development.md
validation:
  links:
    anchors: warn     # with strict: a link to a missing heading fails the build
