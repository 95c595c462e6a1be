"""Certificates with explicit constants: Halanay rates (:mod:`.halanay`), exact decay rates of linear DDEs
(:mod:`.spectral`), Lipschitz constants by sampling and SDP (:mod:`.lipschitz`), and Lyapunov-Halanay /
Lyapunov-Krasovskii stability and ISS certificates for the Lur'e DDEs of :mod:`.lure` (:mod:`.lyapunov`: the
functionals and their LMIs in :mod:`.lmi`, the rate search in :mod:`.search`, the exact rates of the frozen systems
in :mod:`.rates`), solved by the package's own conic methods (:mod:`.conic`) or by Clarabel and SCS through cvxpy,
one after the other (:mod:`.sdp`); the stage-error DDEs of a design (:mod:`.stage_dde`), the whole-loop cascade
certificate and the certified minimal m (:mod:`.cascade`), and destabilising switching slope signals
(:mod:`.switching`). The names below are the public interface: import them from here."""

from typing import TYPE_CHECKING

from .._lazy import attach

if TYPE_CHECKING:  # the real imports, for mypy and the documentation; at run time they load on first use
    from .cascade import (
        BlockBound,
        CascadeCertificate,
        MScan,
        ScanRow,
        cascade_certificate,
        cascade_checks,
        growth_bound,
        scan_m,
    )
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
    from .lmi import Functional, LmiSolution
    from .lure import KNOWN_SECTORS, LureDDE, closed_loop_dde, linear_dde, observer_error_dde
    from .lyapunov import (
        DEFAULT_ORDER,
        MARGIN_ORDER,
        DelayMargin,
        IssCertificate,
        SearchRecord,
        StabilityCertificate,
        certified_delay_margin,
        halanay_lmi_certificate,
        iss_certificate,
        krasovskii_certificate,
        overshoot,
        stability_certificate,
    )
    from .rates import LinearisationRates, SectorGain, linearisation_rates, sector_gain
    from .spectral import SpectralResult, scalar_roots_lambertw, spectral_abscissa
    from .stage_dde import StageDynamics, open_loop_dde, stage_block, stage_dynamics
    from .switching import SwitchingResult, SwitchingSignal, monodromy, simulate_switched, switching_counterexample

__getattr__, __dir__, __all__ = attach(__name__, __file__)
