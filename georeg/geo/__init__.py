"""CRS handling (pyproj) and georeferenced rasters (rasterio)."""
