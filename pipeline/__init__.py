"""meshseg: spectral segmentation of triangle meshes as a pipeline of pluggable stages."""

__version__ = "0.1.0"
