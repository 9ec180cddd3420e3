# OIDN luminance denoising, SRd inference and YUV composition (same versions as requirements.txt).
channels: [conda-forge, nodefaults]
dependencies:
  - python=3.11
  - c-compiler  # builds specdenoise's C kernel (-e ..)
  - pip
  - pip:
      - pyoidn==2.5.1.0
      - onnxruntime==1.32.0
      - numpy==2.4.6
      - OpenEXR==3.5.3
      - -e ..
