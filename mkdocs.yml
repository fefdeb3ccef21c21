# The docs site: `mkdocs build --strict` (or `mkdocs serve` to read it at localhost:8000).
# Pages come from docs/; the reference is generated from the docstrings by mkdocstrings.
site_name: keplerfast
site_description: Symplectic integration of the pendulums and the Kepler problem, with a Rust core
docs_dir: docs
site_dir: site

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default

nav:
  - Home: index.md
  - The systems: systems.md
  - Long horizons: long_horizon.md
  - Events and chosen times: events.md
  - Public interface: api.md
  - Command line: cli.md
  - Pictures: plots.md
  - Benchmarks: benchmarks.md
  - Reference: reference.md

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true

validation:
  nav:
    omitted_files: info   # a page joins the nav in its own commit; until then it is built, not listed
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
