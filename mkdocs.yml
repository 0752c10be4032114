# The documentation site: `python -m mkdocs build --strict` (tests/foundation/test_docs.py runs it),
# `python -m mkdocs serve` to read it while editing. Pages are Markdown under docs/.
site_name: mde-planner
site_description: Planning with multiple models and learned model preconditions on a Franka Panda (ROS 2 Jazzy)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  # no web fonts: the site must read the same on a robot network without internet access
  font: false
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy

# every broken link or anchor is an error under --strict, not a silent 404
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # tables from the files the benches write, at build time: `--8<-- "bench/results/x.md"` on a line
  # of its own (paths from the repository's root); a file that is not there fails the build.
  # mdecli/doc_site.py (below) puts each included file's headings under the page's and names its commit
  - pymdownx.snippets:
      base_path: ['.']
      check_paths: true

hooks:
  - mdecli/doc_site.py

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Using the stack: usage.md
  - Interface reference: interfaces.md
  - Configuration: configuration.md
  - Models and MDEs: models.md
  - Adding a task, skill or model: extending.md
  - Operations: operations.md
  - The real robot: real-robot.md
  - Calibration: calibration.md
  - Results: results.md
  - Earlier results: history.md
  - Studies: studies.md
  - Notes from the build: notes.md
