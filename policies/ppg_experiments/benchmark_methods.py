"""The methods ``ppg-benchmark`` runs: their names, how each SRPNet variant scores a push, which run by
default, in which experiments, and which paired differences are reported."""

from .checkpoints import SRPNET, SRPNET_NO_IMAGE

SPAGHETTI, TILING, RANDOM = "spaghetti", "tiling", "random"
SRPNET_EXPECTED = "srpnet_expected"  # the same network, a push scored by its expected new area
SRPNET_PRIOR = "srpnet_prior"  # its scores blended with the image-blind SRPNet's (prior_weight of them)
SRPNET_FEEDBACK = "srpnet_feedback"  # its revisit discount learned from the trial (revisit_from_trial)
SRPNET_GENTLE = "srpnet_gentle"  # no push predicted to press the plant harder than force_budget_n
SRPNET_ENSEMBLE = "srpnet_ensemble"  # its scores' lower bound over it and ensemble_checkpoints (pessimism)
SRPNET_ONLINE = "srpnet_online"  # fine-tuned on the trial's own pushes as it goes (online_steps)
# How a method scores a push where it overrides its checkpoint (SRPNetConfig.scoring, chosen on validation
# seeds for each checkpoint): srpnet_expected by the sum of the predicted probabilities; every other
# SRPNet method as its checkpoint does
SCORING_OF = {SRPNET_EXPECTED: "expected"}
# the full SRPNet's checkpoint, planned otherwise
SRPNET_VARIANTS = (SRPNET_EXPECTED, SRPNET_PRIOR, SRPNET_FEEDBACK, SRPNET_GENTLE, SRPNET_ENSEMBLE, SRPNET_ONLINE)
BENCHMARK_METHODS = (SRPNET, *SRPNET_VARIANTS, SRPNET_NO_IMAGE, SPAGHETTI, TILING, RANDOM)
CANDIDATES = (SRPNET_FEEDBACK, SRPNET_GENTLE, SRPNET_ENSEMBLE, SRPNET_ONLINE)  # run on request
DEFAULT_METHODS = tuple(m for m in BENCHMARK_METHODS if m not in CANDIDATES)
# a first push has no trial to learn from: feedback and online learning are srpnet there; a force budget
# binds from the first
SINGLE_STEP_METHODS = (*DEFAULT_METHODS, SRPNET_GENTLE, SRPNET_ENSEMBLE)
EXPLORATION_METHODS = (TILING, SPAGHETTI, SRPNET_NO_IMAGE, SRPNET, *SRPNET_VARIANTS)  # Fig. 5
TARGETED_METHODS = (SPAGHETTI, SRPNET_NO_IMAGE, SRPNET, *SRPNET_VARIANTS)  # Fig. 6: no tiling
# The paired differences reported (same seeds): SRPNet minus each of these
COMPARED_WITH = {
    SRPNET: (SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_EXPECTED: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_PRIOR: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_FEEDBACK: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_GENTLE: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_ENSEMBLE: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
    SRPNET_ONLINE: (SRPNET, SRPNET_NO_IMAGE, SPAGHETTI, TILING),
}
