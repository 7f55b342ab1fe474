# Documentation site: pip install -e ".[docs]" && mkdocs build --strict (or mkdocs serve).
site_name: nhpbc
site_description: Distributed IDA-PBC for heterogeneous teams of nonholonomic, fully actuated and underactuated robots
docs_dir: docs
site_dir: site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

# docs/hooks.py adds the generated pages (scenario schema, API reference) and
# the project files under repo/, and rewrites links that leave docs/.
hooks:
  - docs/hooks.py

exclude_docs: |
  *.py
  __pycache__/

# Broken links and anchors fail the strict build, not only missing pages.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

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
            show_root_heading: false
            show_root_toc_entry: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary: true

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Tutorial: tutorial_single_robot.md
  - How-to:
      - Describe your team in YAML: teams.md
      - Add your own robot: add_a_robot.md
      - Extend nhpbc (model, law, design): extending.md
      - Robots from URDF: robots.md
      - Sweeps and basin maps: sweeps.md
      - Agents as processes (zenoh): distributed.md
  - Gallery: gallery.md
  - Theory: theory.md
  - Known limits: known_limits.md
  - Scenario files:
      - Reference: yaml_reference.md
      - Schema (generated): yaml_schema.md
  # docs/hooks.py appends one page per public module to this section.
  - API reference:
      - Overview: api/index.md
  - References: references.md
  - Project:
      - README: repo/README.md
      - Shipped scenarios: repo/scenarios/README.md
      - Changelog: repo/CHANGELOG.md
      - Contributing: repo/CONTRIBUTING.md
      - URDF robots:
          - Overview: repo/urdf/README.md
          - arm3: repo/urdf/arm3/README.md
          - diff_drive: repo/urdf/diff_drive/README.md
          - pvtol: repo/urdf/pvtol/README.md
          - cart_pendulum: repo/urdf/cart_pendulum/README.md
          - planar3: repo/urdf/planar3/README.md
