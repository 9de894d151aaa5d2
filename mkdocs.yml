site_name: tips_gym
site_description: >-
  Teaching Imitative Policies in State-space (TIPS) as a Gymnasium wrapper:
  learning a policy from corrective feedback on how the state should change.
docs_dir: docs
site_dir: build/site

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
  - Concepts: concepts.md
  - Teaching with the keyboard: keyboard.md
  - Tasks:
      - iiwa fishing: tasks/fishing.md
      - iiwa laser drawing: tasks/laser-drawing.md
  - Selection, horizon and ensembles: selection.md
  - The paper's comparison:
      - Tele-operation and demonstrations: teleoperation.md
      - BC and GAIL: baselines.md
      - Running the study: study.md
      - Results: results.md
  - Command line: cli.md
  - API: api.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
