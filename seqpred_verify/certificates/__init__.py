"""Certificates with explicit constants: Halanay rates (:mod:`.halanay`), exact decay rates of linear DDEs
(:mod:`.spectral`), Lipschitz constants by sampling and SDP (:mod:`.lipschitz`), and Lyapunov-Halanay /
Lyapunov-Krasovskii stability and ISS certificates (:mod:`.lyapunov`, solved by the package's interior-point
method :mod:`.margin_ipm` or by Clarabel). The names below are the public interface: import them from here."""

from .halanay import HalanayCertificate, halanay_certificate, halanay_rate, halanay_residual
from .lipschitz import (
    VARIANTS,
    LipschitzBound,
    lipschitz_bounds,
    lipschitz_exact_linear,
    lipschitz_exact_structured,
    lipschitz_lower,
    lipschitz_sdp,
    structured_map,
)
from .lyapunov import (
    KNOWN_SECTORS,
    IssCertificate,
    LinearisationRates,
    LureDDE,
    StabilityCertificate,
    closed_loop_dde,
    halanay_lmi_certificate,
    iss_certificate,
    krasovskii_certificate,
    linearisation_rates,
    observer_error_dde,
    stability_certificate,
)
from .spectral import SpectralResult, scalar_roots_lambertw, spectral_abscissa

__all__ = [
    "HalanayCertificate",
    "halanay_certificate",
    "halanay_rate",
    "halanay_residual",
    "VARIANTS",
    "LipschitzBound",
    "lipschitz_bounds",
    "lipschitz_exact_linear",
    "lipschitz_exact_structured",
    "lipschitz_lower",
    "lipschitz_sdp",
    "structured_map",
    "KNOWN_SECTORS",
    "IssCertificate",
    "LinearisationRates",
    "LureDDE",
    "StabilityCertificate",
    "closed_loop_dde",
    "halanay_lmi_certificate",
    "iss_certificate",
    "krasovskii_certificate",
    "linearisation_rates",
    "observer_error_dde",
    "stability_certificate",
    "SpectralResult",
    "scalar_roots_lambertw",
    "spectral_abscissa",
]
