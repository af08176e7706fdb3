# The documentation site: `make docs` builds it into site/ (offline: no CDN fonts or scripts);
# `make test` builds it with --strict, so a broken link, a missing reference or a docstring that does not
# render fails the tests.
site_name: mjquad
site_description: A MuJoCo-physics quadcopter laboratory
docs_dir: docs
site_dir: site
use_directory_urls: false          # the built site opens from the file system, page by page
exclude_docs: |
  tools/
hooks:
  - docs/tools/hooks.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false                      # the system's fonts: no Google Fonts request
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

extra:
  generator: false                 # no "Made with Material" link

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/tools/griffe_roles.py:RstRoles
            docstring_style: google   # an Args:/Returns: section that does not parse is a warning
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 3

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:           # TeX shown as TeX, without delimiters: no math script is loaded
      generic: true
      tex_inline_wrap: ["", ""]
      tex_block_wrap: ["", ""]
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true            # a snippet whose file is missing fails the build

extra_css:
  - assets/extra.css

nav:
  - Home: index.md
  - User guide:
      - Flying and the command line: guide/flying.md
      - The controller contract: guide/controllers.md
      - Airframes: guide/airframes.md
      - Perturbations and robust gains: guide/robustness.md
      - Linear analysis: guide/linear.md
      - Environments: guide/environments.md
      - Sensors and estimation: guide/sensing.md
      - Real Crazyflie flights: guide/real_flights.md
      - The committed validation: results/validation/report.md
      - The Crazyflie firmware's controllers: guide/crazyflie_firmware.md
      - The committed closed loop: results/closed_loop/report.md
      - mjquad's controllers on the flights' setpoints: results/own_controllers/report.md
      - The same with back-stepping's defaults: results/own_controllers/defaults/report.md
      - The comparison study and the paper's claims: guide/study.md
      - The committed report: results/compare/report.md
      - The sensing rows' report: results/sensing/report.md
      - Many vehicles at once: guide/batch.md
      - Performance: guide/performance.md
      - Reproducibility: guide/reproducibility.md
      - Known limitations: guide/limitations.md
      - Examples: guide/examples.md
  - The maths: MODEL_AND_CONTROL.md
  - Design:
      - Design: DESIGN.md
      - Style: STYLE.md
      - Code map: code_map.md
  - API reference: api.md
  - Changelog: changelog.md
