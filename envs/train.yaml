# SRd training, ONNX export and inference (same versions as requirements.txt).
channels: [conda-forge, nodefaults]
dependencies:
  - python=3.11
  - c-compiler  # builds specdenoise's C kernel (-e ..)
  - pip
  - pip:
      - --extra-index-url https://download.pytorch.org/whl/cpu
      - torch==2.13.0
      - pytorch-msssim==1.0.0
      - onnx==1.23.2
      - onnxruntime==1.32.0
      - numpy==2.4.6
      - OpenEXR==3.5.3
      - matplotlib==3.11.2
      - tqdm==4.70.1
      - -e ..
