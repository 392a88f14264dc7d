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
  - Gallery:
      - The notebooks: gallery.md
      - "Quick start: one orbit": examples/quickstart.ipynb
      - A 2-D FLI map: examples/map.ipynb
      - Your own FLI map: examples/own_map.ipynb
      - Replay in rerun: examples/replay.ipynb
      - "From a map to its orbits": examples/explore.ipynb
  - Using nonschw-ti:
      - Command line: cli.md
      - Spec files: specs.md
      - Scans: scans.md
      - "Can I trust this map?": trust.md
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
      - Systems: systems.md
      - Schemes: schemes.md
      - Beyond the paper: beyond.md
      - Reproduction report: reproduction.md
  - Performance: performance.md
  - Tests: testing.md
  - Dependencies: dependencies.md
  - Roadmap: roadmap.md

hooks:
  - tools/mkdocs_examples.py  # examples/*.ipynb become pages of the site, read from examples/ (their one copy)
  - tools/docs_tables.py      # the tables that restate code, made afresh from the registries and the parser

plugins:
  - search
  # the gallery: every notebook is executed during the build, a failing cell fails it; the
  # rendered page carries the outputs and the .ipynb beside it (include_source). No cache: a
  # cached page would keep the outputs of an older package.
  - mkdocs-jupyter:
      include: ["examples/*.ipynb"]
      execute: true
      allow_errors: false
      include_source: true
      ignore_h1_titles: true  # (the nav's short titles, not the notebooks' headings)
      cache: false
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
