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
  highlightjs: true
  hljs_languages: [yaml]
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
  __pycache__/
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - attr_list
  - admonition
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
  - YAML reference: reference.md
  - Command line: cli.md
  - Python API: python_api.md
  - Finger relocation: relocation.md
  - Gallery: gallery.md
  - Section 4 claims: section4.md
