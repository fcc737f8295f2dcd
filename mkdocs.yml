site_name: wmm-gym
site_description: Random-Profile trajectory planning of wheeled mobile manipulators as a Gymnasium environment
docs_dir: docs
site_dir: site
strict: true
nav:
  - Home: index.md
  - The robot model: model.md
  - Bringing a robot: robots.md
  - The benchmark problems: problems.md
  - The refinement: refinement.md
  - Learned policies: rl.md
  - Command line: cli.md
  - Benchmarks: benchmarks.md
  - API reference:
      - Problems and robots: api/tasks.md
      - The evaluator (RPA fitness): api/rpa.md
      - The refinement: api/refine.md
      - The environments: api/envs.md
      - Optimisers: api/optimisers.md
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
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - tables
  - toc:
      permalink: true
