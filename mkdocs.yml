# The documentation site: `make docs` (docs/make_figures.py makes the figures
# in docs/img/, then `mkdocs build --strict` writes site/).
#
# Why mkdocs (with the material theme and mkdocstrings) rather than Sphinx:
# * the pages are plain Markdown, as the README and docs/model.md always were,
#   so they read the same on a repository browser and on the site, and their
#   ```python >>> blocks run as doctests under pytest exactly as the README's
#   do (pyproject.toml [tool.pytest.ini_options]: --doctest-glob); MyST would
#   need its own directives for the same;
# * mkdocstrings-python reads the package statically (griffe): the API
#   reference comes from the docstrings (NumPy style) and from the stub of the
#   Rust extension (python/thelen/_core.pyi) without importing thelen, so it
#   needs no built extension and none of the optional extras (JAX, Dask,
#   MuJoCo) to document them;
# * everything installs from PyPI as wheels (mkdocs, mkdocs-material,
#   mkdocstrings[python]: the `dev` extra), and `--strict` turns every
#   warning (a broken link, a missing figure, a docstring it cannot parse)
#   into a failed build.
site_name: thelen
site_description: The Thelen 2003 muscle-tendon model, exact and fast, as OpenSim defines it
docs_dir: docs
site_dir: site
# the figures' script and the docstrings' extension are not pages
exclude_docs: |
  make_figures.py
  make_parameters.py
  griffe_docstrings.py
  hooks.py

# GitHub-style lists right after a paragraph line (docs/hooks.py)
hooks:
  - docs/hooks.py

theme:
  name: material
  # the system's fonts: the site makes no request to a font service (it reads offline)
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - toc.follow
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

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
          paths: [python]
          options:
            # >>> examples and Sphinx roles of the docstrings, read for Markdown
            extensions:
              - docs/griffe_docstrings.py:ThelenDocstrings
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            # the annotations are mostly Any: the docstrings' Parameters give the types
            show_signature_annotations: false
            # public names only: a module's __all__ where it has one, else no _names
            filters: public
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: true
            heading_level: 2

validation:
  omitted_files: info  # a page not in the nav yet is reported, not an error
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# Pages written elsewhere join here as they land (see docs/development.md).
nav:
  - Home: index.md
  - Installation: installation.md
  - Quickstart: quickstart.md
  - The OpenSim workflow:
      - From files to results: workflow.md
      - Trials, starts and versions: trials.md
      - OpenSim files thelen reads: files.md
  - Formulations:
      - Which model, and the decisions: formulations.md
      - opensim2 (OpenSim 2.x), equation by equation: model.md
      - opensim4 (OpenSim 4.x), equation by equation: opensim4.md
      - opensim3 and opensim3.0 (OpenSim 3.x): opensim3.md
  - Co-simulation: cosimulation.md
  - Parameter sweeps: sweeps.md
  - Gradients and calibration: gradients.md
  - Valid domain and errors: domain.md
  - Reliability: reliability.md
  - Speed:
      - Benchmarks: benchmarks.md
      - End to end, as a user feels it: speed.md
  - API reference:
      - api/index.md
      - thelen: api/thelen.md
      - Muscle parameters: api/parameters.md
      - thelen.io: api/io.md
      - Sweeps: api/sweeps.md
      - thelen.jax and thelen.fit: api/jax.md
      - Plots and curves: api/plot.md
      - Errors: api/errors.md
      - Reference implementations: api/reference.md
  - Development: development.md
