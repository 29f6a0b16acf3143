site_name: unicam
site_description: Batched, differentiable camera models for PyTorch
repo_name: unicam

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - toc.follow

extra_css:
  - stylesheets/extra.css

# Included by pages (snippets) or run by hand, not pages themselves.
exclude_docs: |
  generated/
  figures.py
  check_snippets.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Conventions: conventions.md
  - Camera models:
      - models/index.md
      - Pinhole: models/pinhole.md
      - UCM: models/ucm.md
      - EUCM: models/eucm.md
      - Double Sphere: models/ds.md
      - Kannala-Brandt (KB4): models/kb4.md
      - Radial-tangential (RadTan): models/radtan.md
      - Mei (omni-radtan): models/mei.md
      - OpenCV (full model): models/opencv.md
      - FOV (Devernay-Faugeras): models/fov.md
      - COLMAP thin prism fisheye: models/thin_prism_fisheye.md
      - Project Aria fisheye (rad-tan thin prism): models/rad_tan_thin_prism_fisheye.md
      - Panoramic projections: models/panoramic.md
  - Tutorials:
      - Rectifying a fisheye image for OpenCV: tutorials/rectification.md
      - Converting a calibration: tutorials/converting.md
      - Inside your own depth network: tutorials/depth-network.md
      - Calibrating a camera from a video: tutorials/calibrate.md
      - Learning intrinsics from a video: tutorials/selfcalib.md
  - Calibration files: calibration-files.md
  - Command line: command-line.md
  - Comparison with other tools: comparison.md
  - Benchmarks: benchmarks.md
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
            # the models' parameters are documented in their class docstrings; the base class
            # gives each class its signature at run time, which static analysis cannot see
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            members_order: source
            show_root_heading: true
