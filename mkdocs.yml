site_name: sadem
site_description: SA-DEM, stiffness-aware dual-stage reinforcement learning for extrinsic dexterity
docs_dir: docs
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - autorefs:
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_submodules: true
            show_source: false
            show_root_heading: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The world:
      - The scene and the step: world/scene.md
      - The stiffness model: world/stiffness.md
      - Objects and your own meshes: world/objects.md
      - The two environments: world/envs.md
  - Learning:
      - The agent and its presets: learning/agent.md
      - Training, resuming, shipping: learning/training.md
  - The high level: high-level.md
  - Evaluation:
      - Evaluation protocol: evaluation.md
      - Results: results.md
      - Evaluation grid report: report.md
      - Experiment history: history.md
  - The real robot:
      - The pipeline and its twin: real-robot.md
      - Running it on hardware: hardware.md
  - Benchmarks: benchmarks.md
  - API reference:
      - sadem.core: api/core.md
      - sadem.sim: api/sim.md
      - sadem.nets: api/nets.md
      - sadem.priors: api/priors.md
      - sadem.tasks: api/tasks.md
      - sadem.reward: api/reward.md
      - sadem.envs: api/envs.md
      - sadem.agents: api/agents.md
      - sadem.policies: api/policies.md
      - sadem.evaluation: api/evaluation.md
      - sadem.pipeline: api/pipeline.md
      - sadem.real: api/real.md
      - sadem.training: api/training.md
