# The documentation site: `uv run --group docs mkdocs serve` (live preview) or
# `uv run --group docs mkdocs build --strict` (what CI runs: a broken link, a missing
# include or an unresolved API reference fails the build).
site_name: skelarm
site_description: Simulate and control planar robot arms
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      # The plugin distributions' READMEs (their PyPI pages) are included, not copied.
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths:
            - packages/skelarm/src
            - plugins/skelarm-tasks-reaching/src
            - plugins/skelarm-tasks-tracking/src
            - plugins/skelarm-ctrl-classic/src
            - plugins/skelarm-ctrl-reaching/src
            - plugins/skelarm-ctrl-mpc/src
            - plugins/skelarm-gui/src
            - plugins/skelarm-study/src
            - plugins/skelarm-gym/src
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenario files: scenario.md
  - "Tutorial: scripting experiments": scripting.md
  - Tasks:
      - Reaching: tasks/reaching.md
      - Tracking: tasks/tracking.md
  - Controllers:
      - Joint-space trackers: controllers/classic.md
      - Human-like reaching: reaching_controllers.md
      - Model predictive control: controllers/mpc.md
  - The kernel: kernel.md
  - Run logs: logs.md
  - Reproduction: reproduction.md
  - Studies: studies.md
  - Gymnasium environments: gym.md
  - Command line: cli.md
  - Reliability: reliability.md
  - GUI:
      - Simulators: gui.md
      - Player and teach recorder: gui_player_recorder.md
  - Writing a plugin:
      - Hooks and records: plugins.md
      - A plugin template: plugin-template.md
  - API reference:
      - skelarm: reference/skelarm.md
      - Task plugins: reference/tasks.md
      - Controller plugins: reference/controllers.md
      - skelarm-gui: reference/gui.md
      - skelarm-study: reference/study.md
      - skelarm-gym: reference/gym.md
