site_name: hopfield-id
site_description: Online gray-box parameter estimation with Hopfield neural networks
docs_dir: docs
exclude_docs: |
  hooks.py
  javascripts/vendor/mathjax/README.md
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    - scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  # shipped with the site (docs/javascripts/vendor/mathjax), so pages render offline
  - javascripts/vendor/mathjax/tex-svg-full.js

# Tables generated from the code at build time (estimator settings from the registry).
hooks:
  - docs/hooks.py

plugins:
  - search
  - gallery:
      examples_dirs: examples
      gallery_dirs: docs/generated/gallery
      filename_pattern: "\\.py$"
      abort_on_example_error: true
      within_subsection_order: FileNameSortKey
      image_scrapers: [matplotlib]
      reset_modules: [matplotlib]
      download_all_examples: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2
            show_if_no_docstring: false

not_in_nav: |
  /generated/gallery/mg_execution_times.md

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorial: tutorial.md
  - Examples: generated/gallery
  - Model files: model-files.md
  - Estimators:
      - estimators/index.md
      - Choosing an estimator: choosing-an-estimator.md
      - recommended: estimators/recommended.md
      - hopfield: estimators/hopfield.md
      - gradient: estimators/gradient.md
      - rls: estimators/rls.md
      - projected_rls: estimators/projected_rls.md
      - kalman: estimators/kalman.md
      - nlms: estimators/nlms.md
      - sliding_window: estimators/sliding_window.md
      - continuous_ls: estimators/continuous_ls.md
      - bounded_gain_forgetting: estimators/bounded_gain_forgetting.md
      - filtered_hopfield: estimators/filtered_hopfield.md
      - highorder_hopfield: estimators/highorder_hopfield.md
      - nonlinear_gradient: estimators/nonlinear_gradient.md
      - ekf: estimators/ekf.md
      - consistent: estimators/consistent.md
      - Classical baselines compared: baselines.md
  - Paper reproduction:
      - reproduction.md
      - Section 5.1, manipulator: manipulator.md
      - Section 5.2, high-order networks: high-order.md
  - Real data (EMPS): emps.md
  - Robots from URDF: robots.md
  - Real robot data: real-robot.md
  - Adaptive control: adaptive.md
  - Sweeps on Dask: sweeps.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Conventions: conventions.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - hopfield_id.model: api/model.md
      - hopfield_id.data: api/data.md
      - hopfield_id.estimators: api/estimators.md
      - hopfield_id.simulation: api/simulation.md
      - hopfield_id.studies: api/studies.md
      - hopfield_id.report: api/report.md
      - hopfield_id.control: api/control.md
      - hopfield_id.robots: api/robots.md
      - hopfield_id.signals: api/signals.md
      - errors and progress: api/errors.md
