"""Paper-reproduction benchmarks behind ``dmeda bench``."""
