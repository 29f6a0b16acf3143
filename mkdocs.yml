site_name: unicam
site_description: Batched, differentiable camera models for PyTorch
repo_name: unicam

theme:
  name: material
  features:
    - content.code.copy

# Included by pages (snippets) or run by hand, not pages themselves.
exclude_docs: |
  generated/
  figures.py

nav:
  - Home: index.md
  - Rectification and conversion: rectification.md
  - Calibration files: calibration-files.md
  - Command line: command-line.md
  - API reference: api.md

markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      # Relative to the working directory: run mkdocs from the repository root (dev.py does).
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: google
            members_order: source
            show_root_heading: true
