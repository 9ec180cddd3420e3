"""specdenoise: denoising spectral Monte Carlo renders (SRd chroma + OIDN luminance in YUV)."""

__version__ = "0.1.0"
