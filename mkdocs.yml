site_name: spherekit
site_description: Spherical geometry for panoramic images and optical flow
repo_url: https://github.com/spherekit/spherekit
docs_dir: docs
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - User guide:
      - Getting started: getting-started.md
      - Conventions: conventions.md
      - Projections: projections.md
      - Flow fields: flows.md
      - Metrics: metrics.md
      - Data: data.md
      - Command line: cli.md
      - Migrating from pyequilib / py360convert: migrating.md
  - Flow models:
      - Flow models: models.md
      - PriOr-RAFT: prior-raft.md
      - GMA and SKFlow: gma-skflow.md
      - Comparison methods: baselines.md
      - Planar models on panoramas: planar-on-sphere.md
      - Official checkpoints: checkpoints.md
      - Ablations: ablations.md
  - Reference:
      - Core geometry and resampling: api/core.md
      - IO and visualization: api/io.md
      - Hypothesis strategies: api/strategies.md
  - Development:
      - Performance: performance.md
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
            docstring_options:
              # a Returns section is one value: its wrapped lines are one description, not one row each
              returns_multiple_items: false
            # `[name][]` in a docstring resolves in the docstring's own scope (module, class)
            scoped_crossrefs: true
            relative_crossrefs: true
            # API names written as code in docstrings become links (optional ones: see the file)
            extensions:
              - docs/griffe_crossrefs.py
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            show_source: false
            show_root_heading: true
            heading_level: 3
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
exclude_docs: |
  griffe_crossrefs.py
  make_figures.py
  make_planar_figure.py
