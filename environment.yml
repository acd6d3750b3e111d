# Conda environment for safecl. The pinned pip set is the same as requirements-lock.txt.
name: safecl
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r requirements-lock.txt
