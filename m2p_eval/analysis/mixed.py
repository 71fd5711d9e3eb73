"""An ordinal (cumulative link) mixed model of the ratings of every piece together.

A rating is one of the five answers (1 = clearly generated ... 5 = clearly human), seen as a
latent value ``eta + e`` (``e`` standard logistic) cut at four thresholds ``c1 < ... < c4``::

    P(rating <= k) = logistic(c_k - eta)
    eta = effect[condition] + participant[p] + piece[q] (+ clip[piece, condition])

the parameterisation of R's ``ordinal::clmm(rating ~ condition + (1 | participant) +
(1 | piece))``: an effect is a log odds ratio of answering higher (more "human") than the
reference condition (``human``, else the first), for the same participant and piece. The
participant, piece and clip effects are normal with their own standard deviations; the clip
term (one clip a piece and condition, R's ``(1 | piece:condition)``) is fitted as
``MixedSettings.clip_term`` says: ``auto`` when the design identifies it (some piece has clips in
several conditions and a clip has two or more ratings, median), ``on`` or ``off``. The formula
fitted, in clmm's terms, is :func:`formula`'s.

The model is fitted by NUTS (NumPyro, on JAX; target acceptance 0.95) with weakly informative
priors: effects N(0, 2.5) log odds; standard deviations half-normal(2); the first threshold
N(0, 3) and the logarithms of the gaps between thresholds N(0, 1). Intervals are equal-tailed
95 % posterior quantiles. An effect's or a threshold's estimate is its posterior mean; a standard
deviation's is its median (its posterior is skewed, and the half-normal prior holds it off 0: a
spread whose interval reaches near 0 is no evidence of one), with the mean beside. NumPyro's
split R-hat and effective sample size are reported for every
parameter, with the divergent transitions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from m2p_eval.errors import InputError

ANSWERS = 5
#: The scale's midpoint, 3 ("can't tell"): the answers above it are 4 and 5 (indices 3, 4).
MIDPOINT = 3
#: Diagnostics beyond which the report warns.
MAX_R_HAT, MIN_ESS = 1.01, 400
#: NUTS step size adaptation target (NumPyro default 0.8): higher, smaller steps, fewer
#: divergent transitions in the funnel of a spread near 0 (the clip term, often)
TARGET_ACCEPT = 0.95


@dataclass(frozen=True)
class MixedSettings:
    """NUTS: ``chains`` chains of ``warmup`` adaptation then ``draws`` kept draws each."""

    chains: int = 4
    warmup: int = 1000
    draws: int = 1000
    seed: int = 0
    progress: bool = True  # (without its bar, NumPyro 0.22 compiles the sampler at every run)
    clip_term: str = "auto"  # one of analysis.settings.CLIP_TERMS


@dataclass
class MixedFit:
    """A fitted model: its parameters' posterior summaries, the predicted answers per condition
    for a typical participant and piece (their effects 0), and the sampler's diagnostics."""

    reference: str
    conditions: list[str]
    clip_term: bool
    parameters: pd.DataFrame
    answers: pd.DataFrame
    fitted_shares: pd.DataFrame  # condition x answer 1-5: the model's shares for these ratings
    #: per condition, P(an answer above the scale's midpoint, 4 or 5) for a typical participant
    #: and piece: ``condition, estimate, ci_low, ci_high`` (the one-condition design's measure)
    above_midpoint: pd.DataFrame = field(default_factory=pd.DataFrame)
    diagnostics: dict = field(default_factory=dict)

    @property
    def formula(self) -> str:
        """The model fitted, in R's clmm terms."""
        return formula(self.clip_term)

    def effects(self) -> pd.DataFrame:
        return self.parameters[self.parameters["kind"] == "effect"]

    def warnings(self) -> list[str]:
        d = self.diagnostics
        said = []
        if d["max_r_hat"] > MAX_R_HAT:
            said.append(f"R-hat up to {d['max_r_hat']:.3f} (over {MAX_R_HAT}): the chains disagree")
        if d["min_ess"] < MIN_ESS:
            said.append(f"effective samples down to {d['min_ess']:.0f} (under {MIN_ESS})")
        if d["divergences"]:
            said.append(f"{d['divergences']} divergent transitions")
        return said


def has_mixed_model() -> bool:
    try:
        import numpyro  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class _Coded:
    participant: np.ndarray
    piece: np.ndarray
    clip: np.ndarray
    condition: np.ndarray
    rating: np.ndarray  # 0-4
    sizes: tuple[int, int, int, int]  # participants, pieces, clips, conditions


def _code(frame: pd.DataFrame, conditions: list[str], clip_term: bool) -> _Coded:
    participant = pd.Categorical(frame["participant_id"].astype(str))
    piece = pd.Categorical(frame["piece"].astype(str))
    clip = pd.Categorical(frame["piece"].astype(str) + "\x00" + frame["condition"].astype(str))
    condition = pd.Categorical(frame["condition"], categories=conditions)
    if (condition.codes < 0).any():
        unknown = sorted(set(frame["condition"]) - set(conditions))
        raise InputError(f"--mixed-model: conditions {unknown} are not among {conditions}.")
    return _Coded(
        participant=np.asarray(participant.codes, dtype=np.int32),
        piece=np.asarray(piece.codes, dtype=np.int32),
        clip=np.asarray(clip.codes if clip_term else np.zeros(len(frame)), dtype=np.int32),
        condition=np.asarray(condition.codes, dtype=np.int32),
        rating=np.asarray(frame["rating"], dtype=np.int32) - 1,
        sizes=(
            len(participant.categories),
            len(piece.categories),
            len(clip.categories) if clip_term else 0,
            len(conditions),
        ),
    )


def formula(clip_term: bool) -> str:
    """The model fitted, as R's ``ordinal::clmm`` writes it (the clip is piece:condition)."""
    return "rating ~ condition + (1 | participant) + (1 | piece)" + (
        " + (1 | piece:condition)" if clip_term else ""
    )


def identifies_clip_term(frame: pd.DataFrame) -> bool:
    """Whether a clip (piece, condition) effect can be told from the rating noise: some piece
    was rated in several conditions and a clip has two or more ratings (median)."""
    per_clip = frame.groupby(["piece", "condition"]).size()
    several = frame.groupby("piece")["condition"].nunique().max() >= 2
    return bool(several and per_clip.median() >= 2)


_SAMPLERS: dict = {}


def _sampler(sizes: tuple[int, int, int, int], settings: MixedSettings):
    """The NUTS sampler for data of these sizes, made once (JAX compiles it on the first run;
    a later fit of data of the same sizes reuses it)."""
    key = (sizes, settings.chains, settings.warmup, settings.draws, settings.progress)
    if key in _SAMPLERS:
        return _SAMPLERS[key]
    import jax
    import numpyro
    import numpyro.distributions as dist
    from numpyro.infer import MCMC, NUTS

    n_participants, n_pieces, n_clips, n_conditions = sizes

    def model(participant, piece, clip, condition, rating=None):
        effect = jax.numpy.zeros(1)  # one condition: the intercept form, thresholds alone
        if n_conditions > 1:
            free = numpyro.sample("effect", dist.Normal(0.0, 2.5).expand([n_conditions - 1]))
            effect = jax.numpy.concatenate([effect, free])
        first = numpyro.sample("first_threshold", dist.Normal(0.0, 3.0))
        gaps = numpyro.sample("log_gaps", dist.Normal(0.0, 1.0).expand([ANSWERS - 2]))
        cut = numpyro.deterministic(
            "thresholds",
            first
            + jax.numpy.concatenate([jax.numpy.zeros(1), jax.numpy.cumsum(jax.numpy.exp(gaps))]),
        )
        eta = effect[condition]
        for name, n, index in (
            ("participant", n_participants, participant),
            ("piece", n_pieces, piece),
            ("clip", n_clips, clip),
        ):
            if n:
                sd = numpyro.sample(f"sd_{name}", dist.HalfNormal(2.0))
                z = numpyro.sample(f"z_{name}", dist.Normal(0.0, 1.0).expand([n]))
                eta = eta + sd * z[index]
        numpyro.sample("rating", dist.OrderedLogistic(eta, cut), obs=rating)

    # the chains advance together in one compiled program ("vectorized"): measured faster here
    # than a CPU device a chain ("parallel"), whose every run took as long as the first
    mcmc = MCMC(
        NUTS(model, target_accept_prob=TARGET_ACCEPT),
        num_warmup=settings.warmup,
        num_samples=settings.draws,
        num_chains=settings.chains,
        chain_method="vectorized",
        progress_bar=settings.progress,
        jit_model_args=True,
    )
    # NumPyro turns the bar off where CI or PYTEST_XDIST_WORKER is set, and without it every
    # run compiles the sampler again (about 1.5 s a fit, a 12 s first compile aside): keep ours
    mcmc.progress_bar = settings.progress
    _SAMPLERS[key] = mcmc
    return mcmc


def _summary(name: str, kind: str, values: np.ndarray, r_hat: float, ess: float) -> dict:
    """values: (chains, draws); the estimate a spread's median, else the mean."""
    flat = values.reshape(-1)
    low, median, high = np.quantile(flat, [0.025, 0.5, 0.975])
    return {
        "parameter": name,
        "kind": kind,
        "estimate": float(median if kind == "spread" else flat.mean()),
        "mean": float(flat.mean()),
        "median": float(median),
        "sd": float(flat.std(ddof=1)),
        "ci_low": float(low),
        "ci_high": float(high),
        "prob_positive": float((flat > 0).mean()) if kind == "effect" else float("nan"),
        "r_hat": round(float(r_hat), 4),
        "ess": int(ess),
    }


def answer_probabilities(effect: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """P(answer = 1..5) for linear predictor ``effect`` (..., ) and thresholds (..., 4)."""
    below = 1.0 / (1.0 + np.exp(-(thresholds - effect[..., None])))
    cumulative = np.concatenate([below, np.ones(below.shape[:-1] + (1,))], axis=-1)
    return np.diff(cumulative, axis=-1, prepend=0.0)


def fit_mixed_model(
    frame: pd.DataFrame, conditions: list[str], settings: MixedSettings = MixedSettings()
) -> MixedFit:
    """Fit the model to ratings with columns participant_id, piece, condition, rating (1-5);
    ``conditions`` in order, the first the reference."""
    if not has_mixed_model():
        raise InputError(
            "--mixed-model needs NumPyro and JAX: pip install 'm2p-eval[mixed]' "
            "(make setup installs them)."
        )
    # one order of the ratings whatever the file's (a survey's export orders them by arrival):
    # the sampler's sums, and so its draws, then depend on the ratings alone
    frame = frame.sort_values(
        ["participant_id", "piece", "condition", "rating"], kind="mergesort"
    ).reset_index(drop=True)
    clip_term = settings.clip_term == "on" or (
        settings.clip_term == "auto" and identifies_clip_term(frame)
    )
    coded = _code(frame, conditions, clip_term)
    import jax
    from numpyro.diagnostics import summary

    mcmc = _sampler(coded.sizes, settings)
    started = time.perf_counter()
    mcmc.run(
        jax.random.PRNGKey(settings.seed),
        coded.participant,
        coded.piece,
        coded.clip,
        coded.condition,
        rating=coded.rating,
    )
    seconds = time.perf_counter() - started
    samples = {k: np.asarray(v, dtype=np.float64) for k, v in mcmc.get_samples(True).items()}
    diverging = int(np.asarray(mcmc.get_extra_fields()["diverging"]).sum())
    stats = summary({k: v for k, v in samples.items()}, group_by_chain=True)

    parameters = _parameter_table(samples, stats, conditions).assign(formula=formula(clip_term))
    # the sampled parameters' diagnostics (thresholds and effects are among them or made of them)
    sampled = [k for k in stats if not k.startswith("thresholds")]
    r_hats = np.concatenate([np.atleast_1d(stats[k]["r_hat"]) for k in sampled])
    ess = np.concatenate([np.atleast_1d(stats[k]["n_eff"]) for k in sampled])

    free = samples.get("effect", np.zeros(samples["thresholds"].shape[:-1] + (0,)))
    effect = np.concatenate([np.zeros(free.shape[:-1] + (1,)), free], axis=-1)
    effect = effect.reshape(-1, len(conditions))
    thresholds = samples["thresholds"].reshape(-1, ANSWERS - 1)
    answers = _answer_table(effect, thresholds, conditions)
    # the answers the model expects for the study's own ratings (its participants and pieces):
    # what the observed shares are checked against; 500 draws are plenty for a share, and keep
    # the (draws x ratings) arrays small
    fitted_shares = _fitted_shares(samples, effect, thresholds, coded, frame, conditions)
    import numpyro

    return MixedFit(
        reference=conditions[0],
        conditions=list(conditions),
        clip_term=clip_term,
        parameters=parameters,
        answers=answers,
        fitted_shares=fitted_shares,
        above_midpoint=_above_midpoint(effect, thresholds, conditions),
        diagnostics={
            "chains": settings.chains,
            "warmup": settings.warmup,
            "draws": settings.draws,
            "seed": settings.seed,
            "target_accept": TARGET_ACCEPT,
            "divergences": diverging,
            "max_r_hat": float(np.nanmax(r_hats)),
            "min_ess": float(np.nanmin(ess)),
            "seconds": seconds,
            "ratings": len(frame),
            "participants": coded.sizes[0],
            "pieces": coded.sizes[1],
            "clips": coded.sizes[2],
            "software": f"NumPyro {numpyro.__version__}, JAX {jax.__version__}",
        },
    )


def _parameter_table(samples: dict, stats: dict, conditions: list[str]) -> pd.DataFrame:
    """The effects, the spreads and the thresholds, each with its interval and diagnostics."""
    rows = []
    for i, condition in enumerate(conditions[1:]):
        rows.append(
            _summary(
                f"{condition} vs {conditions[0]}",
                "effect",
                samples["effect"][..., i],
                stats["effect"]["r_hat"][i],
                stats["effect"]["n_eff"][i],
            )
        )
    for name in ("participant", "piece", "clip"):
        if f"sd_{name}" in samples:
            s = stats[f"sd_{name}"]
            rows.append(
                _summary(f"sd {name}", "spread", samples[f"sd_{name}"], s["r_hat"], s["n_eff"])
            )
    for k in range(ANSWERS - 1):
        s = stats["thresholds"]
        rows.append(
            _summary(
                f"threshold {k + 1}|{k + 2}",
                "threshold",
                samples["thresholds"][..., k],
                s["r_hat"][k],
                s["n_eff"][k],
            )
        )
    return pd.DataFrame(rows)


def _answer_table(effect: np.ndarray, thresholds: np.ndarray, conditions: list[str]):
    """Each condition's predicted answer shares and expected answer, with 95% intervals."""
    answers = []
    for i, condition in enumerate(conditions):
        p = answer_probabilities(effect[:, i], thresholds)
        expected = (p * np.arange(1, ANSWERS + 1)).sum(axis=1)
        for k, values in [*((str(k + 1), p[:, k]) for k in range(ANSWERS)), ("mean", expected)]:
            low, high = np.quantile(values, [0.025, 0.975])
            answers.append(
                {
                    "condition": condition,
                    "answer": k,
                    "estimate": float(values.mean()),
                    "ci_low": float(low),
                    "ci_high": float(high),
                }
            )
    return pd.DataFrame(answers)


def _above_midpoint(effect: np.ndarray, thresholds: np.ndarray, conditions: list[str]):
    """Per condition, the posterior of P(answer 4 or 5) for a typical participant and piece."""
    rows = []
    for i, condition in enumerate(conditions):
        values = answer_probabilities(effect[:, i], thresholds)[:, MIDPOINT:].sum(axis=1)
        low, high = np.quantile(values, [0.025, 0.975])
        rows.append(
            {
                "condition": condition,
                "estimate": float(values.mean()),
                "ci_low": float(low),
                "ci_high": float(high),
            }
        )
    return pd.DataFrame(rows)


def _fitted_shares(samples, effect, thresholds, coded, frame, conditions) -> pd.DataFrame:
    """The answers the model expects for the study's own ratings, per condition."""
    n_draws = effect.shape[0]
    keep = np.arange(0, n_draws, max(1, n_draws // 500))
    flat = {k: v.reshape((-1,) + v.shape[2:]) for k, v in samples.items()}
    eta = effect[keep][:, coded.condition]
    for name, index in (
        ("participant", coded.participant),
        ("piece", coded.piece),
        ("clip", coded.clip),
    ):
        if f"sd_{name}" in flat:
            eta = eta + flat[f"sd_{name}"][keep, None] * flat[f"z_{name}"][keep][:, index]
    expected = answer_probabilities(eta, thresholds[keep, None, :]).mean(axis=0)
    return (
        pd.DataFrame(expected, columns=range(1, ANSWERS + 1))
        .groupby(np.asarray(frame["condition"]))
        .mean()
        .reindex(conditions)
    )
