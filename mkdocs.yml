site_name: jaxrisk
site_description: Semantic-metric Bayesian risk fields in JAX
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # README.md's install, demo and test text is the one source: the pages include it
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # parameters are documented by their names and shapes; several share a line
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The method: method.md
  - Glossary: glossary.md
  - Conventions: conventions.md
  - Tasks:
      - Scoring: scoring.md
      - Planning: planning.md
      - Recordings: recordings.md
      - Dataset jobs: jobs.md
      - Training: training.md
      - Adaptation: adaptation.md
      - Evaluation: evaluation.md
      - Backbone: backbone.md
      - Model bundles: bundles.md
      - Command line: cli.md
      - Viewing in Rerun: rerun.md
      - From PyTorch: torch.md
  - API reference: api.md
  - Benchmarks: benchmarks.md
  - Architecture: layout.md
