# The documentation site: `mkdocs serve` (after make setup-test), `make docs` builds it with
# --strict (make test runs it).
site_name: m2p-eval
site_description: Perception studies of generated pianist motion (MIDI2Pose, ISMIR 2018)
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - toc.follow
    - content.code.copy
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Running a study: running-a-study.md
  - Study designs: designs.md
  - Commands: commands.md
  - The survey and deployment: survey.md
  - Analysing the ratings: analysis.md
  - The model and its experiments: model.md
  - Live: live.md
  - Speed: speed.md
  - Formats: formats.md
  - Conventions and layout: conventions.md
  - Guarantees: guarantees.md
