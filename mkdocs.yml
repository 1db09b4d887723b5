# The documentation site: `mkdocs build --strict` (CI) or `mkdocs serve` (pip install -e ".[docs]").
site_name: rac
site_description: Adaptive control of kinematically redundant robot arms (Luo, Ahmad & Zribi, 1992) on Pinocchio models
docs_dir: docs
site_dir: site
strict: true
# pages as viewer.html next to img/ and figures/: the raw <img> tags resolve the same on the
# site, on GitHub and from file://
use_directory_urls: false
exclude_docs: |
  _griffe_rest.py
# the example study's own summary (rac sweep's summary.md), linked from experiment-files.md
not_in_nav: |
  study/summary.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # rac's Args name several parameters at once ("q, qd: ...") and give types in
              # the signature, not the docstring: neither is a defect worth a warning
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - docs/_griffe_rest.py
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Guide:
      - Getting started: getting-started.md
      - Your own torque loop: torque-loop.md
      - Sampled loops and gains: sampled-loops.md
      - "Update laws: learning the parameters": update-laws.md
      - Conventions: conventions.md
      - Experiment files and sweeps: experiment-files.md
  - Reproduction:
      - "Section 6: choices and results": section6.md
      - The report of a full run: reproduction.md
  - Equations: equations.md
  - Real arms: real-arms.md
  - A Franka arm: franka.md
  - Viewer: viewer.md
  - Performance: performance.md
  - Errors & exit statuses: errors.md
  - metrics.json: metrics.md
  - Layout: layout.md
  - API reference:
      - api/index.md
      - rac: api/rac.md
      - rac.robot: api/robot.md
      - rac.task: api/task.md
      - rac.controllers: api/controllers.md
      - rac.analysis: api/analysis.md
      - rac.sim: api/sim.md
      - rac.hw: api/hw.md
      - rac.experiments: api/experiments.md
      - rac.viz: api/viz.md
      - rac.errors: api/errors.md
