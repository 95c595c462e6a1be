"""Certificates: Halanay rates, spectral abscissae, Lipschitz bounds, stability certificates."""
