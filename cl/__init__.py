"""OpenCL kernel sources of aic_cl, shipped as package data (found by ``aic_cl.opencl``)."""
