"""Running the generated code: compile and cache the library, bind kernels (ctypes) or the VM fallback."""
