site_name: nonschw-ti
site_description: >-
  Charged-particle orbits around deformed (non-Schwarzschild) black holes in a magnetic field:
  explicit symplectic time-transformed integrators in Taichi, Poincaré sections and fast Lyapunov
  indicators.
docs_dir: docs
site_dir: build/site   # build/ is git-ignored
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

nav:
  - Home: index.md
  - Using nonschw-ti:
      - Command line: cli.md
      - Spec files: specs.md
      - Scans: scans.md
      - Stored data: data.md
      - Replay and figures: replay.md
      - Distributed scans: distributed.md
  - Python:
      - Python API: api.md
      - API reference: reference.md
      - Architecture: architecture.md
  - Physics:
      - Physics and numerics: physics.md
      - Chaos indicators: indicators.md
      - Schemes: schemes.md
      - Beyond the paper: beyond.md
      - Reproduction report: reproduction.md
  - Performance: performance.md
  - Tests: testing.md
  - Roadmap: roadmap.md

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            show_if_no_docstring: false
            docstring_options:
              # the docstrings name several parameters per entry and leave types to the
              # signatures; do not let that fail the strict build
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
