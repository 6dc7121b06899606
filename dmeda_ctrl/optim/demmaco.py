"""Continuous DE-MMACO: rotation-invariant ACO_R archive sampling with MMAS bounds, hybridised with DE.

The paper (Table 1, Fig. 7) applies DE-MMACO to continuous test functions without giving
the continuous algorithm.  The toolbox builds it (:ref:`model-optimisation`) from
ACO_R-style archive sampling (Socha & Dorigo 2008), MMAS-style bounds (Stützle & Hoos
2000), DE mutation and binomial crossover with P_cr, and factor coefficients adapting with
the iteration count (paper Fig. 3), as follows.

Pheromone = a Gaussian model learned from the ants
    ACO_R samples each ant around a guide drawn from the ranked solution archive with
    rank-kernel weights ω_l ∝ exp(−(l−1)²/(2q²k²)).  Here the kernel weights rank the
    best half of the model ants of an iteration and deposit them into a *model*
    N(m, σ² C): the mean m is the ω-weighted recombination of those ants, and C is the
    pheromone *field* — it evaporates and is reinforced,
    C ← (1 − ρ_μ − ρ_1) C + ρ_μ Σ ω_l y_l y_lᵀ + ρ_1 p pᵀ − ρ_− Σ ω_l⁻ ỹ_l ỹ_lᵀ,
    with y_l = (x_l − m_old)/σ the successful steps, p an evolution path (the rank-one
    "trail" of consecutive mean moves) and a *negative* deposit from the worst half
    (steps ỹ rescaled to Mahalanobis length √D; weight ``negative`` × ρ_μ).  Sampling in
    the eigenframe of C makes the colony rotation invariant (axis-aligned ACO_R is not,
    which is what hurts it on the non-separable Schwefel 1.2).  The global step σ follows
    cumulative step-size adaptation.  In plain terms, this model part *is* the CMA-ES
    update (Hansen 2016, with the active/negative update of Jastrebski & Arnold 2006) with
    its learning rates multiplied by ``deposit_gain`` (default 3; total bounded by
    ``deposit_max`` so low dimensions stay stable) and λ = ``ants`` — the faster
    pheromone learning is what lets it beat CMA-ES's conservative defaults at a
    25 000-evaluation budget on the paper's D = 30 functions.
Local and global pheromone update (paper Fig. 3: "update local pheromone ... after all ants reach the endpoint, update the global pheromone")
    The model ants of an iteration walk in ``groups`` groups (default 3 of ~15 ants);
    each group deposits on the model before the next group samples (local update), and the
    elite archive / DE state / operator shares are updated once per iteration (global
    update).  Several small deposits per iteration learn the landscape much faster per
    evaluation than one large one (the reason CMA-ES uses small populations).
Uncertainty handling
    At the start the two best initial ants are re-evaluated (2 evaluations).  If the values
    differ the objective is noisy (e.g. Quartic's U[0, 1) term): the colony then uses
    ``groups_noisy`` = 1 group (the whole iteration ranks together, averaging the noise)
    and ``negative_noisy`` = 0 negative deposit.
MMAS bounds
    The pheromone is clamped: every eigenvalue of C lies in [τ_min, τ_max] with
    τ_max = max eig and τ_min = τ_max / ``condition_max``, and σ·√eig is kept within
    [``sigma_min``, ``sigma_max``] × box width; on stagnation (no archive improvement for
    ``stagnation`` iterations) the model is re-initialised around the archive best, as
    MMAS re-initialises its trails.
DE hybrid
    A share of the ants is produced by DE/current-to-pbest/1 with binomial crossover
    (JADE, Zhang & Sanderson 2009) over the elite solution archive: v = x_i + F(x_pbest − x_i)
    + F(x_r1 − x_r2), u_j = v_j if rand < P_cr (or j = j_rand) else x_ij, with F and P_cr
    drawn around SHADE success-history means (Tanabe & Fukunaga 2013).  The DE share
    (in [``de_share_min``, ``de_share_max``] = [0.05, 0.25]) follows the two operators'
    rates of ants that improve on the archive best.  The DE ants help most on the noisy,
    separable Quartic; the model ants on the rotated Schwefel 1.2.
Factor coefficients with the iteration count (paper Fig. 3)
    The p of p-best and the kernel locality q shrink linearly with the fraction of the
    budget used (exploration early, exploitation late).

The elite archive (size ``archive``) keeps the best solutions ever evaluated; the result is
its best member.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import replace, require_in_range, require_positive

from .acor import kernel_weights
from .base import Optimizer, Run, reflect_into_bounds, register, require_int
from .pso import progress_of

__all__ = ["DEMMACO", "DEMMACOOptions"]


@dataclass(frozen=True)
class DEMMACOOptions:
    """Options of :class:`DEMMACO`.

    Parameters
    ----------
    ants : int or None
        Ants (new solutions) per iteration; None = 2·(4 + ⌊3 ln D⌋) (at least 8).  The
        paper protocol uses 50.
    archive : int or None
        Elite archive size k (DE parents, result); None = ``ants``.
    q_start, q_end : float
        ACO_R kernel locality at the start / end of the run (selected share of ants).
    deposit_gain : float
        Multiplier of the CMA-ES learning rates of the pheromone covariance.
    deposit_max : float
        Upper bound of the total deposit rate per iteration (binds in low dimensions).
    sigma0 : float
        Initial step as a fraction of the box width.
    sigma_min, sigma_max : float
        MMAS bounds on the sampling standard deviation (fractions of the box width).
    condition_max : float
        τ_max/τ_min bound on the eigenvalues of the pheromone covariance.
    stagnation : int
        Iterations without an archive improvement before the model is re-initialised.
    de_share, de_share_min, de_share_max : float
        Initial share of DE ants and its bounds.
    p_start, p_end : float
        p of DE/current-to-pbest at the start / end.
    memory : int
        SHADE success-history length (F and P_cr means).
    groups : int
        The model ants of an iteration walk in this many groups; each group deposits on
        the pheromone before the next samples (local update; at least 4 ants per group).
    groups_noisy : int
        Groups used when the noise probe finds the objective noisy (larger groups average
        the noise in the ranking).
    negative_noisy : float
        ``negative`` used on a noisy objective (a noisy ranking makes the worst ants'
        steps mostly noise, so by default they deposit nothing).
    noise_probe : bool
        Re-evaluate the two best initial ants once (2 evaluations) to detect noise.
    negative : float
        Rate of the negative pheromone of the worst ants, relative to the positive deposit
        (0 disables it).
    """

    ants: int | None = None
    archive: int | None = None
    q_start: float = 0.3
    q_end: float = 0.2
    deposit_gain: float = 3.0
    deposit_max: float = 0.3
    sigma0: float = 0.3
    sigma_min: float = 1e-300
    sigma_max: float = 1.0
    condition_max: float = 1e14
    stagnation: int = 60
    de_share: float = 0.1
    de_share_min: float = 0.05
    de_share_max: float = 0.25
    p_start: float = 0.2
    p_end: float = 0.05
    memory: int = 10
    negative: float = 0.5
    groups: int = 3
    groups_noisy: int = 1
    negative_noisy: float = 0.0
    noise_probe: bool = True

    def __post_init__(self) -> None:
        if self.ants is not None:
            require_int("ants", self.ants, 4)
        if self.archive is not None:
            require_int("archive", self.archive, 4)
        require_in_range("q_start", self.q_start, 0.0, 1.0, low_open=True)
        require_in_range("q_end", self.q_end, 0.0, 1.0, low_open=True)
        require_positive("deposit_gain", self.deposit_gain)
        require_in_range("deposit_max", self.deposit_max, 0.0, 1.0, low_open=True)
        require_positive("sigma0", self.sigma0)
        require_positive("sigma_min", self.sigma_min)
        require_positive("sigma_max", self.sigma_max)
        require_in_range("condition_max", self.condition_max, 1.0, math.inf)
        require_int("stagnation", self.stagnation, 1)
        require_in_range("de_share_min", self.de_share_min, 0.0, 1.0)
        require_in_range("de_share_max", self.de_share_max, self.de_share_min, 1.0)
        require_in_range("de_share", self.de_share, self.de_share_min, self.de_share_max)
        require_in_range("p_start", self.p_start, 0.0, 1.0, low_open=True)
        require_in_range("p_end", self.p_end, 0.0, 1.0, low_open=True)
        require_int("memory", self.memory, 1)
        require_in_range("negative", self.negative, 0.0, 1.0)
        require_int("groups", self.groups, 1)
        require_int("groups_noisy", self.groups_noisy, 1)
        require_in_range("negative_noisy", self.negative_noisy, 0.0, 1.0)
        if not isinstance(self.noise_probe, bool):
            raise ConfigError(f"noise_probe must be true or false, got {self.noise_probe!r}")


class _Pheromone:
    """Gaussian model N(m, σ²C) with evaporation/deposit and MMAS bounds (see module doc)."""

    def __init__(self, m: np.ndarray, sigma: float, width: np.ndarray, o: DEMMACOOptions, lam: int) -> None:
        n = m.size
        self.n = n
        self.o = o
        self.width = width
        self.m = m.copy()
        self.sigma = sigma
        self.C = np.diag((width / width.mean()) ** 2)
        self.pc = np.zeros(n)
        self.ps = np.zeros(n)
        self.chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
        self.lam = lam
        self._eig()

    def _eig(self) -> None:
        C = (self.C + self.C.T) / 2.0
        ev, B = np.linalg.eigh(C)
        top = max(float(ev.max()), 1e-300)
        ev = np.clip(ev, top / self.o.condition_max, top)  # MMAS: tau_min <= tau <= tau_max
        self.C = (B * ev) @ B.T
        self.B, self.d = B, np.sqrt(ev)
        self.invsqrtC = (B / self.d) @ B.T

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        Z = rng.standard_normal((n, self.n))
        # MMAS bound on the sampling standard deviation along each principal axis
        span = self.sigma * self.d
        lo = self.o.sigma_min * self.width.mean()
        hi = self.o.sigma_max * self.width.mean()
        span = np.clip(span, lo, hi)
        return self.m + (Z * span) @ self.B.T

    def deposit(self, X: np.ndarray, w: np.ndarray, worst: np.ndarray | None = None) -> None:
        """Evaporate and reinforce with the ranked ants *X* (best first) and weights *w*.

        *worst* (worst last) are the worst ants, whose steps get negative pheromone.
        """
        n, o = self.n, self.o
        mueff = 1.0 / np.sum(w**2)
        cs = (mueff + 2.0) / (n + mueff + 5.0)
        ds = 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + cs
        cc = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
        c1 = o.deposit_gain * 2.0 / ((n + 1.3) ** 2 + mueff)
        cmu = max(0.0, o.deposit_gain * 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
        total = c1 + cmu
        if total > o.deposit_max:  # low dimensions: the gained rates would replace C every iteration
            c1, cmu = c1 * o.deposit_max / total, cmu * o.deposit_max / total
        m_old = self.m
        Y = (X - m_old) / self.sigma
        y = w @ Y
        self.m = m_old + self.sigma * y
        self.ps = (1.0 - cs) * self.ps + math.sqrt(cs * (2.0 - cs) * mueff) * (self.invsqrtC @ y)
        hsig = np.linalg.norm(self.ps) / self.chi_n < 1.4 + 2.0 / (n + 1.0)
        self.pc = (1.0 - cc) * self.pc + hsig * math.sqrt(cc * (2.0 - cc) * mueff) * y
        rank_mu = (Y * w[:, None]).T @ Y
        C = (
            (1.0 - c1 - cmu) * self.C
            + c1 * (np.outer(self.pc, self.pc) + (not hsig) * cc * (2.0 - cc) * self.C)
            + cmu * rank_mu
        )
        if worst is not None and worst.shape[0] and o.negative > 0:
            # negative pheromone: the worst ants' steps are evaporated (active covariance update);
            # each step is rescaled to Mahalanobis length sqrt(n) so the update stays bounded
            Yn = (worst - m_old) / self.sigma
            Zn = Yn @ self.invsqrtC
            scale = n / np.maximum(np.sum(Zn**2, axis=1), 1e-300)
            wn = w[::-1][: Yn.shape[0]]
            wn = wn / wn.sum()
            C = C - o.negative * cmu * ((Yn * (wn * scale)[:, None]).T @ Yn)
        self.C = C
        self.sigma *= math.exp(min(1.0, (cs / ds) * (np.linalg.norm(self.ps) / self.chi_n - 1.0)))
        self._eig()


class _SuccessHistory:
    """SHADE memory of successful F and P_cr values."""

    def __init__(self, size: int) -> None:
        self.MF = np.full(size, 0.5)
        self.MCR = np.full(size, 0.5)
        self.k = 0

    def draw(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        r = rng.integers(0, self.MF.size, n)
        cr = np.clip(self.MCR[r] + 0.1 * rng.standard_normal(n), 0.0, 1.0)
        F = np.empty(n)
        todo = np.arange(n)
        while todo.size:  # Cauchy(MF, 0.1) truncated to (0, 1]
            f = self.MF[r[todo]] + 0.1 * np.tan(np.pi * (rng.random(todo.size) - 0.5))
            ok = f > 0
            F[todo[ok]] = np.minimum(f[ok], 1.0)
            todo = todo[~ok]
        return F, cr

    def update(self, F: np.ndarray, cr: np.ndarray, gain: np.ndarray) -> None:
        if F.size == 0:
            return
        w = gain / gain.sum() if gain.sum() > 0 else np.full(gain.size, 1.0 / gain.size)
        self.MF[self.k] = np.sum(w * F**2) / max(np.sum(w * F), 1e-300)
        self.MCR[self.k] = np.sum(w * cr)
        self.k = (self.k + 1) % self.MF.size


@register
class DEMMACO(Optimizer):
    """Continuous DE-MMACO; see the module docstring."""

    name = "de-mmaco"
    Options = DEMMACOOptions

    def _run(self, run: Run) -> None:
        o = self.options
        p = run.problem
        ants = o.ants or max(8, 2 * (4 + int(3.0 * math.log(p.dim))))
        o = replace(o, ants=ants, archive=o.archive or ants)
        width = p.upper - p.lower
        # iteration 1: uniform ants fill the archive
        A = run.uniform(run.batch(max(o.ants, o.archive)))
        fA = run.evaluate(A)
        run.next_iteration()
        order = np.argsort(fA, kind="stable")[: o.archive]
        A, fA = A[order], fA[order]
        groups = o.groups
        if o.noise_probe and not run.done():
            # uncertainty handling: re-evaluate the two best initial ants once; a noisy objective
            # gets one large group (noise averaging) instead of several small ones
            again = run.evaluate(A[:2])
            if np.any(np.isfinite(again) & (again != fA[:2])):
                groups = o.groups_noisy
                o = replace(o, negative=o.negative_noisy)
        model = _Pheromone(A[0].copy(), o.sigma0 * float(width.mean()), width, o, o.ants)
        hist = _SuccessHistory(o.memory)
        share = o.de_share
        stagnant = 0
        while not run.done():
            t = progress_of(run)
            lam = run.batch(o.ants)
            n_de = int(round(share * lam)) if lam > 1 else 0
            n_de = min(n_de, lam - 1)
            n_aco = lam - n_de
            q = o.q_start + (o.q_end - o.q_start) * t
            # model ants walk in groups; each group deposits (local pheromone update)
            X_aco, f_aco = self._model_ants(model, n_aco, q, run, groups)
            X_de, base, F, cr = self._de_trials(A, fA, n_de, t, hist, run)
            f_de = run.evaluate(X_de) if n_de else np.empty(0)
            run.next_iteration()
            X = np.vstack([X_aco, X_de])
            f = np.concatenate([f_aco, f_de])
            # DE: greedy comparison with the parent, SHADE memory update
            if n_de:
                win = f_de < fA[base]
                hist.update(F[win], cr[win], (fA[base] - f_de)[win])
            # operator shares from success (an ant that improves on the archive best)
            share = self._adapt_share(share, f_aco, f_de, fA[0])
            # archive (elitist, no duplicates needed)
            best_before = fA[0]
            A = np.vstack([A, X])
            fA = np.concatenate([fA, f])
            keep = np.argsort(fA, kind="stable")[: o.archive]
            A, fA = A[keep], fA[keep]
            stagnant = 0 if fA[0] < best_before else stagnant + 1
            if stagnant >= o.stagnation or not np.all(np.isfinite(model.C)):
                model = _Pheromone(
                    A[0].copy(),
                    max(model.sigma * float(np.max(model.d)), 1e-3 * float(width.mean())),
                    width,
                    o,
                    o.ants,
                )
                stagnant = 0

    def _model_ants(
        self, model: _Pheromone, n: int, q: float, run: Run, groups: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample *n* ants from the pheromone model in ``groups`` groups, each depositing in turn."""
        p = run.problem
        groups = max(1, min(groups, n // 4))
        Xs, fs = [], []
        for size in np.diff(np.linspace(0, n, groups + 1).round().astype(int)):
            Xg = reflect_into_bounds(model.sample(int(size), run.rng), p.lower, p.upper)
            fg = run.evaluate(Xg)
            Xs.append(Xg)
            fs.append(fg)
            order = np.argsort(fg, kind="stable")
            finite = order[np.isfinite(fg[order])]
            mu = max(1, int(size) // 2)
            if finite.size >= mu:
                model.deposit(Xg[order[:mu]], kernel_weights(mu, q), Xg[finite[::-1][:mu][::-1]])
        return np.vstack(Xs), np.concatenate(fs)

    def _de_trials(
        self, A: np.ndarray, fA: np.ndarray, n: int, t: float, hist: _SuccessHistory, run: Run
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """DE/current-to-pbest/1/bin trial vectors from the archive."""
        o = self.options
        p = run.problem
        rng = run.rng
        k, d = A.shape
        if n == 0:
            return np.empty((0, d)), np.empty(0, dtype=int), np.empty(0), np.empty(0)
        pp = o.p_start + (o.p_end - o.p_start) * t
        n_p = max(2, int(round(pp * k)))
        base = rng.integers(0, k, n)
        pbest = rng.integers(0, min(n_p, k), n)
        r1 = rng.integers(0, k, n)
        r2 = rng.integers(0, k, n)
        F, cr = hist.draw(n, rng)
        V = A[base] + F[:, None] * (A[pbest] - A[base]) + F[:, None] * (A[r1] - A[r2])
        mask = rng.random((n, d)) < cr[:, None]
        mask[np.arange(n), rng.integers(0, d, n)] = True
        U = np.where(mask, V, A[base])
        # bound handling: midpoint between parent and violated bound
        U = np.where(p.lower > U, (A[base] + p.lower) / 2.0, U)
        U = np.where(p.upper < U, (A[base] + p.upper) / 2.0, U)
        return U, base, F, cr

    def _adapt_share(self, share: float, f_aco: np.ndarray, f_de: np.ndarray, threshold: float) -> float:
        o = self.options
        if f_de.size == 0 or f_aco.size == 0:
            return share
        s_de = (np.sum(f_de < threshold) + 0.5) / (f_de.size + 1.0)
        s_aco = (np.sum(f_aco < threshold) + 0.5) / (f_aco.size + 1.0)
        target = s_de / (s_de + s_aco)
        share = 0.8 * share + 0.2 * target
        return float(np.clip(share, o.de_share_min, o.de_share_max))
