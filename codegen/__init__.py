"""C programs that drive the generated kernels (benchmark, closed-loop example)."""
