"""Analysis of the closed loops: stationary points and certificates."""

from ._impedance_pwa import contact_equilibrium, impedance_pwa
from ._contact_loop import ContactLoop, impedance_contact_loop, observer_contact_loop
from ._law_loops import contact_loop
from ._decay_rate import DecayRate, max_decay_rate
from ._lyapunov import Certificate, certify
from ._robust import (KSearch, RobustCertificate, RobustVerification, SwitchingWitness, certify_robust,
                      contact_hurwitz_limit, max_certified_k, switching_witness)
from ._sos import PolynomialLyapunov
from ._recession import recession_feasible, recession_limit, recession_system
from ._bouncing import BouncingOrbit, BouncingSearch, bouncing_orbits
from ._observer_pwa import observer_impedance_pwa
from ._integral_pwa import IntegralContactLoop, integral_impedance_loop, observer_integral_impedance_pwa
from ._pwa import Cell, PiecewiseAffineSystem
from ._pwa_io import load_pwa_system
from ._separation import SeparationCertificate, separation_certificate
from ._static import LoopEquilibrium, observer_loop_equilibrium
from ._verify import Verification

__all__ = ["LoopEquilibrium", "observer_loop_equilibrium", "SeparationCertificate",
           "separation_certificate", "Cell", "PiecewiseAffineSystem", "impedance_pwa",
           "contact_equilibrium", "observer_impedance_pwa", "load_pwa_system", "Certificate", "Verification", "certify",
           "DecayRate", "max_decay_rate",
           "ContactLoop", "impedance_contact_loop", "observer_contact_loop"]
__all__ += ["contact_loop"]
__all__ += ["IntegralContactLoop", "integral_impedance_loop", "observer_integral_impedance_pwa"]
__all__ += ["RobustCertificate", "RobustVerification", "certify_robust", "KSearch", "max_certified_k",
            "contact_hurwitz_limit", "SwitchingWitness", "switching_witness", "PolynomialLyapunov"]
__all__ += ["recession_system", "recession_feasible", "recession_limit"]
__all__ += ["BouncingOrbit", "BouncingSearch", "bouncing_orbits"]

from ._lure import (  # noqa: E402
    CircleMargin,
    LureSystem,
    PopovMargin,
    contact_lure_system,
    contact_slope,
    hurwitz_limit,
)
from ._popov_margins import check_solver, circle_criterion, popov_lmi, popov_sweep  # noqa: E402
from ._popov import ContactPopov, PopovAnalysis, impedance_popov, plot_popov, popov_criterion  # noqa: E402

from ._sampled import (  # noqa: E402
    SampledCertificate,
    SampledKLimit,
    SampledVerification,
    certify_sampled,
    certify_sampled_law,
    sampled_contact_loop,
    sampled_k_limit,
    spectral_radius_limit,
)

__all__ += ["SampledCertificate", "SampledKLimit", "SampledVerification", "certify_sampled",
            "certify_sampled_law", "sampled_contact_loop", "sampled_k_limit", "spectral_radius_limit"]

__all__ += ["LureSystem", "PopovMargin", "CircleMargin", "PopovAnalysis", "ContactPopov",
            "popov_sweep", "popov_lmi", "popov_criterion", "circle_criterion", "hurwitz_limit",
            "contact_lure_system", "contact_slope", "impedance_popov", "plot_popov", "check_solver"]
from ._passivity import (PassiveEnvironment, PassivityResult, PassivityWitness, coupled_matrix,  # noqa: E402
                         driving_point_admittance, passivity, simulate_coupled)
__all__ += ["passivity", "PassivityResult", "PassivityWitness", "PassiveEnvironment",
            "driving_point_admittance", "coupled_matrix", "simulate_coupled"]
