# Rendering and the split (same versions as requirements.txt).
channels: [conda-forge, nodefaults]
dependencies:
  - python=3.11
  - c-compiler  # builds specdenoise's C kernel (-e ..)
  - pip
  - pip:
      - mitsuba==3.9.1
      - drjit==1.5.0
      - numpy==2.4.6
      - OpenEXR==3.5.3
      - -e ..
