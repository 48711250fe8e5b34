# The documentation site: `pip install ".[docs]" && mkdocs build --strict` (or `mkdocs serve`).
# Home is README.md and the tutorial is examples/tutorial.ipynb, added by docs/hooks.py
# (one source each); the API reference is generated from the docstrings (mkdocstrings).
site_name: aerialmanip
site_description: Model, control, simulate and teleoperate aerial manipulators with Pinocchio
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks.py
  griffe_docstrings.py
hooks:
  - docs/hooks.py

theme:
  name: material
  font: false           # no web fonts fetched: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle: { icon: material/weather-night, name: Dark mode }
    - scheme: slate
      toggle: { icon: material/weather-sunny, name: Light mode }

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false    # the notebook's code as written; tests/test_notebook.py runs it
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            extensions: [docs/griffe_docstrings.py]
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            show_if_no_docstring: false

validation:
  nav:
    omitted_files: warn        # every page of docs/ is in the navigation
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Install: install.md
  - First flight:
      - Tutorial notebook: tutorial.ipynb
      - Playback and HTML export: viz.md
  - Scenarios:
      - Scenarios: scenarios.md
      - "Results: what the observers buy": results.md
  - "The simulator: run, schedule, steppers": simulator.md
  - "The world: ground, objects, contact": world.md
  - Control and observers:
      - Observers, controllers and actuation: observers.md
      - SE(3) tracking: se3.md
  - Sweeps: sweeps.md
  - Teleop and VR: teleop.md
  - MAVLink: mavlink.md
  - Sensing:
      - Flying on sensors: sensing.md
      - Sensing results: sensing-results.md
      - Sensing sweep: sensing-sweep.md
  - Export to Foxglove and ROS 2: export.md
  - Performance: performance.md
  - Conventions: conventions.md
  - Errata: errata.md
  - API reference:
      - api/index.md
      - Robot and loading: api/robot.md
      - Simulator and scenarios: api/sim.md
      - The stack contract: api/stack.md
      - Sweeps: api/sweep.md
      - Live session: api/live.md
