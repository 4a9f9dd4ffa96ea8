"""Software renderer in Taichi kernels (thesis chapter 2): raster, Blinn-Phong, normal maps, shadow maps."""
