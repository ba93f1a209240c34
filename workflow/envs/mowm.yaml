# The software of every rule, for `snakemake --software-deployment-method conda` (e.g. on a
# cluster). The same pinned install as the README's: Python 3.11, environment.lock, this repo.
# Snakemake copies this file to .snakemake/conda/<hash>.yaml before creating the environment,
# so the relative paths below resolve from there to the repository root.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../environment.lock
      - -e ../..
