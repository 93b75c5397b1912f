"""Location determination: minimal and n-point solvers, refinement and RANSAC/LD resection."""
