site_name: tips_gym
site_description: >-
  Teaching Imitative Policies in State-space (TIPS) as a Gymnasium wrapper:
  learning a policy from corrective feedback on how the state should change.
docs_dir: docs
site_dir: build/site
# The Griffe extension for the docstrings' conventions (docs/hooks/docstrings.py), not a page.
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Switch to dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Switch to light mode

plugins:
  - search
  - autorefs
  # The API reference is generated from the docstrings (docs/api/).
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/hooks/docstrings.py:DocstringDialect
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            # Public members only: those in __all__, or without a leading underscore.
            filters: public
            merge_init_into_class: true
            show_source: false
            show_bases: true
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.details

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own environment: anyenv.md
  - Concepts: concepts.md
  - Simulated teachers: teachers.md
  - Teaching with the keyboard: keyboard.md
  - Teaching from a browser: web.md
  - Tasks:
      - iiwa fishing: tasks/fishing.md
      - iiwa laser drawing: tasks/laser-drawing.md
      - iiwa reach: tasks/reach.md
  - Selection, horizon and ensembles: selection.md
  - Label quality: labels.md
  - The paper's comparison:
      - Tele-operation and demonstrations: teleoperation.md
      - BC and GAIL: baselines.md
      - Running the study: study.md
      - Results: results.md
      - TIPS's options: options.md
      - Robot validations: robots.md
      - Reaction time: reaction-time.md
      - The competence sweep: competence.md
      - Running a user study: user-study.md
      - "Simulated user study: report": data/user-study-simulated/report/report.md
  - Command line: cli.md
  - Package layout: architecture.md
  - Migrating from 0.1: migration.md
  - Contributing: contributing.md
  - API reference:
      - api/index.md
      - Core: api/core.md
      - Feedback and data: api/feedback.md
      - Methods: api/methods.md
      - Tasks: api/tasks.md
      - Baselines: api/baselines.md
      - Presets and runs: api/runs.md
      - Studies: api/study.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
