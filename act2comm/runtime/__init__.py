"""The process around the maths: glibc's allocator, numba's threads, torch's threads,
Lightning's messages, and outputs written atomically."""
