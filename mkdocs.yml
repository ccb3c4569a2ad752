site_name: jaxfiber
site_description: Flexible and rigid bead-chain fibers in Stokes flow, on JAX (free drain, FT and FTS Stokesian dynamics).
repo_url: null
docs_dir: docs
strict: true
theme:
  name: mkdocs
  navigation_depth: 3

# docs/ also holds the figures of the README (kept as static files) and the Griffe extension of this build.
exclude_docs: |
  /griffe_redundant_aliases.py
  /__pycache__/

nav:
  - Home: index.md
  - Physics notes: physics.md
  - API reference:
      - jaxfiber: api/jaxfiber.md
      - jaxfiber.geometry: api/geometry.md
      - jaxfiber.energy: api/energy.md
      - jaxfiber.forces: api/forces.md
      - jaxfiber.flow: api/flow.md
      - jaxfiber.hydro: api/hydro.md
      - jaxfiber.dynamics: api/dynamics.md
      - jaxfiber.integrate: api/integrate.md
      - jaxfiber.analysis: api/analysis.md
      - jaxfiber.scene: api/scene.md
      - jaxfiber.io: api/io.md
      - jaxfiber.apps: api/apps.md

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight:
      use_pygments: true

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_section_style: table
            docstring_options:
              # the types are in the signatures (jaxtyping annotations), not repeated in the docstrings
              warn_missing_types: false
              # "a, b: as for `f`" documents several parameters in one entry (Griffe would warn about it)
              warn_unknown_params: false
              # a Returns section is prose about one value (continuation lines are not indented)
              returns_multiple_items: false
            extensions:
              - docs/griffe_redundant_aliases.py:RedundantAliasesArePublic
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: false
            show_signature_annotations: false
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_if_no_docstring: false
