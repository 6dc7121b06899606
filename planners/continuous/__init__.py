"""Continuous optimisers: DE-MMACO (ACO_R + DE), ACO_R, PSO, GA, scipy DE and CMA-ES adapters."""
