# The scanvib documentation site: `make docs` builds it with
#   .venv/bin/mkdocs build --strict -d site
# The CLI reference (cli.md) is generated at build time from the argparse
# parser by the hook docs/gen_cli.py; it is never written into docs/. The
# hook docs/gen_reference.py fills each room page of the API reference with
# every module the room has at build time.
site_name: scanvib
site_description: >-
  Oscillation suppression for contact-scanning probes: model, controller,
  simulator and analysis (Wang, Shu & Wang, Processes 2024).
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow

hooks:
  - docs/gen_cli.py
  - docs/gen_reference.py

# `mkdocs serve` rebuilds when the package changes (the pages are made from it).
watch:
  - src/scanvib
  - examples

# The hooks are build machinery, not pages of the site.
exclude_docs: |
  gen_cli.py
  gen_reference.py
  griffe_rst.py
  __pycache__/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # The examples page includes the scripts of examples/ (a missing one fails the build).
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            # reStructuredText in docstrings (roles, simple tables, ::) becomes Markdown.
            extensions:
              - docs/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            show_root_heading: true
            show_root_full_path: true
            show_root_toc_entry: true
            show_object_full_path: false
            show_submodules: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - The model: model.md
  - Notation: notation.md
  - Sensors and rig conditions: sensors.md
  - Design in the browser: ui.md
  - CLI reference: cli.md
  - API reference:
      - reference/index.md
      - scanvib (public API): reference/scanvib.md
      - config: reference/config.md
      - gateway: reference/gateway.md
      - model: reference/model.md
      - io: reference/io.md
      - rig: reference/rig.md
      - discrete: reference/discrete.md
      - sim: reference/sim.md
      - analysis: reference/analysis.md
      - tuning: reference/tuning.md
      - identify: reference/identify.md
      - export: reference/export.md
      - suite: reference/suite.md
      - studies: reference/studies.md
      - ui: reference/ui.md
  - Examples: examples.md
