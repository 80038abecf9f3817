# Documentation of stratopt, built with mkdocs (pip install -e ".[docs]").
#   mkdocs build --strict      # writes site/
#   mkdocs serve               # http://127.0.0.1:8000 while editing
# The YAML reference and the CLI page are generated at every build by docs/hooks.py from the
# schemas and the command definitions; the gallery's figures are copied from results/.
site_name: stratopt
site_description: Stratified motion planning with Lie brackets and P. Hall coordinates
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
  # Code is highlighted at build time by Pygments (pymdownx.highlight), not by highlight.js from a
  # CDN: the site loads nothing from another host (tests/test_offline_html.py).
  highlightjs: false
hooks:
  - docs/hooks.py
plugins:
  - search
  # The API reference (docs/api_reference.md) from the docstrings, at build time.
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            # keyword options documented by name (Planner(timing=...)) arrive as **options
            docstring_options:
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            heading_level: 3
exclude_docs: |
  hooks.py
  __pycache__/
extra_css:
  - css/pygments.css
  - css/stratopt.css
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - attr_list
  - admonition
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.superfences
  # $...$ and $$...$$ become MathML at build time (docs/hooks.py, latex2mathml): no script.
  - pymdownx.arithmatex:
      generic: true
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
  - Tutorial: tutorial.md
  - Mathematics: mathematics.md
  - Model equations: models.md
  - YAML reference: reference.md
  - Command line: cli.md
  - Python API: python_api.md
  - API reference: api_reference.md
  - Finger relocation: relocation.md
  - Gallery: gallery.md
  - Section 4 claims: section4.md
