"""FMU export (FMI 3.0 ME, FMI 2.0 CS), validation and the co-simulation master."""
