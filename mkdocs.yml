site_name: helmetopt
site_description: A differentiable JAX optimizer for helmet energy absorbers
docs_dir: docs
strict: true
# Under --strict these warnings fail the build: a page left out of the nav, a link to a
# heading that does not exist.
validation:
  nav:
    omitted_files: warn
  links:
    anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Liner design tutorial: liner.md
  - User guide:
      - Heads, pads, drops and metrics: concepts.md
      - The NFL linear-impactor test: impactor.md
      - Optimal control of the impact force: ocp.md
      - Monte Carlo sweeps and parallel runs: sweeps.md
  - Reference:
      - Configuration: configuration.md
      - Commands: commands.md
      - Model reference: model.md
  - Validation:
      - Closed forms, calibration and the matrix: validation.md
      - Brain strain (MPS95) results: strain_results.md
  - Performance: performance.md
  - API:
      - helmetopt: api/index.md
      - helmetopt.models: api/models.md
      - helmetopt.solvers: api/solvers.md
      - helmetopt.metrics: api/metrics.md
      - helmetopt.scenarios: api/scenarios.md
      - helmetopt.optimize: api/optimize.md
      - helmetopt.io: api/io.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: sphinx
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_signature_annotations: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
