site_name: sadem
site_description: SA-DEM, stiffness-aware dual-stage reinforcement learning for extrinsic dexterity
docs_dir: docs
strict: true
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
