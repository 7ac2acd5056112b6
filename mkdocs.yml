site_name: spherekit
site_description: Spherical geometry for panoramic images and optical flow
repo_url: https://github.com/spherekit/spherekit
docs_dir: docs
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Conventions: conventions.md
  - Core geometry and resampling: api/core.md
  - Projections: projections.md
  - Flow fields: flows.md
  - Metrics: metrics.md
  - IO and visualization: api/io.md
  - Data: data.md
  - PriOr-RAFT: prior-raft.md
  - Flow models: models.md
  - GMA and SKFlow: baselines.md
  - Ablations: ablations.md
  - Planar models on panoramas: planar-on-sphere.md
  - Command line: cli.md
  - Hypothesis strategies: api/strategies.md
  - Performance: performance.md
  - Migrating from pyequilib / py360convert: migrating.md
plugins:
  - search
  # cross-references: `[text][spherekit.name]` in pages and docstrings; a target that is not
  # rendered on some page is a warning, so `strict: true` fails the build on it
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 3
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
exclude_docs: |
  make_figures.py
  make_planar_figure.py
