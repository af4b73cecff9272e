# Software environment of every rule when run with --software-deployment-method conda.
# The default route (README: `make all`) installs the same packages with pip from pyproject.toml.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - -e ../..
