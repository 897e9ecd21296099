"""picfem: particle-in-cell finite element Stokes modelling and stress recovery."""

__version__ = "0.2.0"
