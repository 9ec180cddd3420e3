# Metrics, tables, plots and report images (same versions as requirements.txt).
channels: [conda-forge, nodefaults]
dependencies:
  - python=3.11
  - c-compiler  # builds specdenoise's C kernel (-e ..)
  - pip
  - pip:
      - scikit-image==0.26.0
      - flip-evaluator==1.7
      - matplotlib==3.11.2
      - numpy==2.4.6
      - OpenEXR==3.5.3
      - -e ..
