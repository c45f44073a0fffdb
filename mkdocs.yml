site_name: meshseg
site_description: Spectral segmentation of triangle meshes as a pipeline of pluggable stages
docs_dir: docs
# the scripts in docs/ make its pictures and generated sections; they are not pages
exclude_docs: |
  *.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Configs: configs.md
  - Plugins: plugins.md
  - Batch and Dask: batch.md
  - The viewer: viewer.md
  - Input and robustness: input.md
  - Large meshes: large-meshes.md
  - Hierarchy: hierarchy.md
  - Exporting parts: export.md
  - Blender: blender.md
  - Quality: quality.md
  - Performance: performance.md
  - Code layout: layout.md
  - API reference: api.md
  - Dependencies and citation: dependencies.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight
# with --strict, each of these fails the build: a page missing from the nav, a link to a
# missing page or heading
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            # meshseg.pipeline and meshseg.stages live in the folders pipeline/ and stages/
            extensions: [docs/griffe_folders.py]
