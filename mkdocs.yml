site_name: picfem
site_description: Particle-in-cell finite element Stokes modelling and stress recovery for geodynamics
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Running a model: guide/running.md
      - Beyond the paper, your own model: guide/own-model.md
      - Models without exact solutions: guide/physical-models.md
      - Studies: guide/studies.md
      - Time evolution: guide/evolve.md
      - In ASPECT's terms: guide/aspect.md
  - Reference:
      - Commands: reference/cli.md
      - Python API: reference/api.md
  - Benchmarks:
      - The paper reproduced: benchmarks/paper.md
      - Speed and memory: benchmarks/speed.md
  - Method notes:
      - "The accurate method: Fitted": method/fitted.md
      - "The method for any geometry: Cut": method/cut.md
      - Benchmark definitions: method/benchmarks.md
      - Conventions and departures: method/conventions.md
      - Layout of the code: development/layout.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
exclude_docs: |
  /table_a1/runs.csv
  /beyond/runs.csv
