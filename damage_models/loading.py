"""Drug loading into the cytoplasm through the pores after the squeeze (the study's Eq. 22-25).

The cytoplasm (volume V) takes up drug from the buffer (concentration C_b, constant) by diffusion through
the pores of total area A_pore(t) across a membrane of thickness L (Eq. 23 with Eq. 24)::

    V dC/dt = D_eff (C_b - C) A_pore(t) / L            (C = 0 at t = 0)

so that c = C/C_b obeys dc/dt = k(t) (1 - c), k = D_eff A_pore / (V L), and c = 1 - exp(-int k dt) lies in
[0, 1) and grows with the pore area. The pores reseal exponentially, A_pore = A_pore,0 exp(-beta t),
reaching ``remaining_fraction`` (1e-6) of their initial area after ``pore_lifetime`` (30 s):
beta = ln(1 / 1e-6) / 30 s = 0.4605 1/s. Then (Eq. 25)::

    C/C_b = 1 - exp[ D_eff A_pore,0 / (beta V L) (exp(-beta t) - 1) ]

Choices where the study leaves room (see docs/damage_models.md):

* **Thickness.** L(eps_A) = L0 / (1 + eps_A): the bilayer volume L A is conserved as it stretches. L0 =
  4 nm, the lipid bilayer thickness "about 4 nanometers" (arXiv cond-mat/0403309; 5 nm in the LibreTexts
  biophysics text, the other common figure). The study's own L(eps_A) (Sohrabi & Liu 2017) could not be
  checked. The strain eps_A is, by default, the pore-area weighted mean strain over the open pores
  (``thickness_strain = "pore-weighted"``): then A_pore / L = sum_t A_pore,t (1 + eps_t) / L0 exactly, the
  sum of the fluxes through each pore across its own local thickness.
* **Volume.** ``volume = "cell"`` (default): V is the cell's reference volume, the V_cell of Eq. 25 as
  printed; ``"cytoplasm"``: the cell less the nucleus, the volume the drug actually fills. Reference
  volumes are used (the membranes keep their volume to within 0.4 % in the study's case).
* **max-porosity** (default, the study's choice): Eq. 25 with A_pore,0 the total pore area at the maximum
  porosity of the passage, t = 0 at that moment.
* **mean-porosity**: Eq. 25 with A_pore,0 the time-averaged pore area of the passage, from the first pore
  update with an open pore to the passage's end, and the strain in L(eps_A) averaged over the same time,
  weighted by the pore area. t = 0 at the first open pore.
* **pore-history**: the ODE solved with scipy's solve_ivp. t = 0 at the first pore update with an open pore;
  during the recorded passage k(t) is interpolated linearly (in A_pore/L) between the pore updates; after
  the last update the pores decay at beta from the last recorded value (``after_passage = "end"``) or from
  the maximum, from the time of the maximum (``"max"``).
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import SceneError
from core.scene import in_range, one_of, positive, quantity

PORE_LIFETIME = 30.0                 # s
REMAINING_FRACTION = 1e-6
DIFFUSIVITY = 3e-15                  # m^2/s, Sharei et al. 2013
THICKNESS = 4e-9                     # m, unstrained bilayer
THICKNESS_FLOOR = 2.5e-9
"""Thinner than this (below the ~3 nm hydrophobic core of a bilayer, a stated floor, not a measured one)
L(eps_A) = L0 / (1 + eps_A) describes no bilayer: the loading is reported as outside the model's range."""


def _at_least_two(instance, attribute, value):
    from core.errors import FieldError
    if value < 2:
        raise FieldError(attribute.name, value, "must be an integer >= 2")


@attrs.frozen(kw_only=True)
class LoadingConfig:
    """[loading_model]: the drug uptake over ``duration`` after the squeeze (SI units)."""

    duration: float = quantity(30.0, "time", "loading time the concentration is computed over (the study: 30 s)",
                               check=positive)
    samples: int = quantity(301, None, "number of times in [0, duration] where C/C_b is given", check=_at_least_two)
    diffusivity: float = quantity(DIFFUSIVITY, "diffusivity", "effective membrane diffusivity D_eff (Eq. 22-23); "
                                  "Sharei et al. 2013: 3e-15 m^2/s", check=positive)
    pore_lifetime: float = quantity(PORE_LIFETIME, "time", "time after which the pores have shrunk to "
                                    "remaining_fraction of their initial area (the study: 30 s)", check=positive)
    remaining_fraction: float = quantity(REMAINING_FRACTION, None, "A_pore / A_pore,0 after pore_lifetime (the "
                                         "study: 1e-6); beta = ln(1/remaining_fraction) / pore_lifetime",
                                         check=in_range(0.0, 1.0, lo_open=True, hi_open=True))
    thickness: float = quantity(THICKNESS, "length", "unstrained membrane thickness L0; L = L0 / (1 + eps_A) "
                                "(bilayer volume conserved)", check=positive)
    thickness_strain: str = quantity("pore-weighted", None, "the areal strain eps_A in L(eps_A): 'pore-weighted' "
                                     "(pore-area weighted mean over the open pores), 'membrane' (whole-membrane "
                                     "A/A0 - 1) or 'none' (L = L0)",
                                     check=one_of("pore-weighted", "membrane", "none"))
    volume: str = quantity("cell", None, "V of Eq. 23-25: 'cell' (the cell's volume, Eq. 25's V_cell as printed) "
                           "or 'cytoplasm' (the cell less the nucleus)", check=one_of("cell", "cytoplasm"))

    MOVED = {"exclude_nucleus": "loading_model.volume (true: \"cytoplasm\", false: \"cell\", the default)"}
    """Keys this table had before (an old scene gets told where the setting went)."""


@attrs.frozen(kw_only=True)
class PoreHistoryConfig(LoadingConfig):
    """[loading_model] of pore-history: the LoadingConfig fields and what happens after the passage."""

    after_passage: str = quantity("end", None, "after the last pore update the pores decay at beta from the "
                                  "last recorded pore area ('end') or from the maximum, from its time ('max')",
                                  check=one_of("end", "max"))


# ------------------------------------------------------------------------------------------------------
# Plain functions (SI, no simulation).


def decay_rate(lifetime: float = PORE_LIFETIME, remaining_fraction: float = REMAINING_FRACTION) -> float:
    """beta (1/s) with A_pore(lifetime) / A_pore(0) = remaining_fraction."""
    return math.log(1.0 / remaining_fraction) / lifetime


BETA = decay_rate()


def membrane_thickness(strain, thickness0: float = THICKNESS):
    """L(eps_A) = L0 / (1 + eps_A) (m): the bilayer volume is conserved as its area grows."""
    return thickness0 / (1.0 + np.asarray(strain, dtype=np.float64)) if np.ndim(strain) else \
        thickness0 / (1.0 + float(strain))


def concentration_ratio(t, pore_area: float, volume: float, thickness: float, *, beta: float = BETA,
                        diffusivity: float = DIFFUSIVITY):
    """Eq. 25: C/C_b at times ``t`` (s) for an initial total pore area ``pore_area`` (m^2) decaying at
    ``beta``, a cytoplasm of ``volume`` (m^3) and a membrane ``thickness`` (m)."""
    t = np.asarray(t, dtype=np.float64)
    a = diffusivity * pore_area / (beta * volume * thickness)
    return -np.expm1(a * np.expm1(-beta * t))


def concentration_ratio_from_porosity(t, porosity: float, membrane_area: float, volume: float, strain: float = 0.0,
                                      *, thickness0: float = THICKNESS, beta: float = BETA,
                                      diffusivity: float = DIFFUSIVITY):
    """Eq. 25 from a porosity: A_pore,0 = porosity * membrane_area (the reference area, m^2), L = L0/(1+strain)."""
    return concentration_ratio(t, porosity * membrane_area, volume, membrane_thickness(strain, thickness0),
                               beta=beta, diffusivity=diffusivity)


def time_averaged_pore_area(times, pore_area, strain):
    """(mean pore area m^2, its pore-area weighted mean strain, the averaging time s) over the whole of
    ``times`` (trapezoids); a single sample is its own mean. The mean-porosity reading of Eq. 25."""
    from scipy.integrate import trapezoid
    t, a = np.asarray(times, np.float64), np.asarray(pore_area, np.float64)
    eps = np.broadcast_to(np.asarray(strain, np.float64), t.shape)
    span = float(t[-1] - t[0])
    if span <= 0.0:
        return float(a[0]), float(eps[0]), 0.0
    w = float(trapezoid(a, t))
    return w / span, (float(trapezoid(a * eps, t)) / w if w > 0.0 else 0.0), span


def concentration_ratio_history(t, times, pore_area, volume: float, thickness, *, beta: float = BETA,
                                diffusivity: float = DIFFUSIVITY, after_passage: str = "end",
                                rtol: float = 1e-10, atol: float = 1e-13):
    """C/C_b at ``t`` (s) from the ODE of Eq. 23-24, solved with scipy.integrate.solve_ivp.

    ``times`` (s, increasing, the loading clock: the history starts at or after 0), ``pore_area`` (m^2) and
    ``thickness`` (m, a scalar or one per sample) are the recorded history; between samples the conductance
    A_pore / L is interpolated linearly, before the first sample it is 0. After the last sample the pores
    decay at ``beta``: from the last sample (``after_passage = "end"``) or from the largest A_pore / L of the
    history, from its time (``"max"``), with the thickness of that sample.
    """
    from scipy.integrate import solve_ivp
    t = np.asarray(t, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    g = np.asarray(pore_area, dtype=np.float64) / np.broadcast_to(np.asarray(thickness, np.float64), times.shape)
    out = np.zeros_like(t)
    if times.size == 0 or not np.any(g > 0):
        return out
    k = diffusivity / volume              # c' = k g(t) (1 - c)
    t_last = float(times[-1])
    if after_passage == "end":
        t_ref, g_ref = t_last, float(g[-1])
    elif after_passage == "max":
        i = int(np.argmax(g))
        t_ref, g_ref = float(times[i]), float(g[i])
    else:
        raise ValueError(f"after_passage must be 'end' or 'max', not {after_passage!r}")

    def during(s, c):
        return k * np.interp(s, times, g, left=0.0) * (1.0 - c)

    def after(s, c):
        return k * g_ref * math.exp(-beta * (s - t_ref)) * (1.0 - c)

    c_last = 0.0
    early = t <= t_last
    if times.size > 1 and t_last > 0.0:
        spacing = float(np.min(np.diff(times)))
        te = np.unique(np.append(t[early], t_last))
        sol = solve_ivp(during, (0.0, t_last), [0.0], method="RK45", rtol=rtol, atol=atol,
                        max_step=spacing if spacing > 0 else np.inf, t_eval=te)
        out[early] = sol.y[0][np.searchsorted(te, t[early])]
        c_last = float(sol.y[0, -1])
    late = ~early
    if late.any():
        te = t[late]
        sol = solve_ivp(after, (t_last, float(te[-1])), [c_last], method="DOP853", rtol=rtol, atol=atol,
                        t_eval=te)
        out[late] = sol.y[0]
    return out


# ------------------------------------------------------------------------------------------------------
# The components.


class LoadingModel:
    """C/C_b(t) over ``duration`` after the squeeze, computed in ``finish(sim)`` from the pore model."""

    def __init__(self, cfg: LoadingConfig, context, name: str):
        if name not in ("max-porosity", "mean-porosity", "pore-history"):
            raise ValueError(f"unknown loading model {name!r}")
        self.cfg = cfg
        self.name = name
        self.pores = context.component("pore_model")          # used through core.protocols.PoreModel
        membranes = {m.name: m for m in context.component("membrane_model").membranes}
        if self.pores.membrane_name not in membranes:
            raise SceneError("components.pore_model", self.pores.membrane_name, "names a membrane this scene does "
                             "not have; its membranes: " + ", ".join(membranes))
        u = context.units
        vol = u.from_lattice(membranes[self.pores.membrane_name].reference.volume, "volume")
        self.nucleus_volume = 0.0
        if cfg.volume == "cytoplasm" and self.pores.membrane_name == "cell" and "nucleus" in membranes:
            self.nucleus_volume = u.from_lattice(membranes["nucleus"].reference.volume, "volume")
        self.volume = vol - self.nucleus_volume
        """The volume V of Eq. 23-25 (m^3): the cell's, or its cytoplasm's (``volume``)."""
        self.beta = decay_rate(cfg.pore_lifetime, cfg.remaining_fraction)
        self.time = np.linspace(0.0, cfg.duration, cfg.samples)
        self.ratio: np.ndarray | None = None
        self.used: dict = {}

    def _strain(self, pore_strain, membrane_strain):
        rule = self.cfg.thickness_strain
        if rule == "pore-weighted":
            return pore_strain
        if rule == "membrane":
            return membrane_strain
        return np.zeros_like(np.asarray(pore_strain, dtype=np.float64)) if np.ndim(pore_strain) else 0.0

    def compute(self) -> np.ndarray:
        """C/C_b on ``self.time`` from the pore model's state (also stored in ``self.ratio``)."""
        cfg, mx = self.cfg, self.pores.maximum
        if mx is None:
            a0, eps = 0.0, 0.0
        else:
            a0, eps = mx.pore_area_total, self._strain(mx.pore_strain, mx.membrane_strain)
        L = float(membrane_thickness(eps, cfg.thickness))
        self.used = {"beta": self.beta, "membrane_thickness": L, "thickness_strain": float(eps),
                     "loading_volume": self.volume, "loading_volume_reading": cfg.volume, "initial_pore_area": a0,
                     "effective_diffusivity": cfg.diffusivity}
        if self.name == "max-porosity":
            self.ratio = concentration_ratio(self.time, a0, self.volume, L, beta=self.beta,
                                             diffusivity=cfg.diffusivity)
            return self.ratio
        h = self.pores.history()
        open_ = np.nonzero(h["pore_area"] > 0)[0]
        if open_.size == 0:
            self.ratio = np.zeros_like(self.time)
            self.used.update(loading_start_time=math.nan, initial_pore_area=0.0)
            return self.ratio
        i0 = int(open_[0])
        t0 = float(h["time"][i0])
        if self.name == "mean-porosity":
            return self._mean_porosity(h, i0, t0)
        times = h["time"][i0:] - t0
        thick = membrane_thickness(self._strain(h["pore_strain"][i0:], h["membrane_strain"][i0:]), cfg.thickness)
        self.ratio = concentration_ratio_history(self.time, times, h["pore_area"][i0:], self.volume, thick,
                                                 beta=self.beta, diffusivity=cfg.diffusivity,
                                                 after_passage=cfg.after_passage)
        g = h["pore_area"][i0:] / thick
        j = len(g) - 1 if cfg.after_passage == "end" else int(np.argmax(g))
        self.used.update(loading_start_time=t0, initial_pore_area=float(h["pore_area"][i0 + j]),
                         membrane_thickness=float(thick[j]),
                         thickness_strain=float(self._strain(h["pore_strain"][i0 + j], h["membrane_strain"][i0 + j])))
        return self.ratio

    def _mean_porosity(self, h, i0: int, t0: float) -> np.ndarray:
        """Eq. 25 from the time mean of the pore area over [first open pore, last update] (trapezoids), the
        strain in L(eps_A) its pore-area weighted time mean; a single open update is its own mean."""
        a_mean, eps_mean, span = time_averaged_pore_area(
            h["time"][i0:], h["pore_area"][i0:], self._strain(h["pore_strain"][i0:], h["membrane_strain"][i0:]))
        L = float(membrane_thickness(eps_mean, self.cfg.thickness))
        self.used.update(loading_start_time=t0, initial_pore_area=a_mean, membrane_thickness=L,
                         thickness_strain=eps_mean, averaging_time=span)
        self.ratio = concentration_ratio(self.time, a_mean, self.volume, L, beta=self.beta,
                                         diffusivity=self.cfg.diffusivity)
        return self.ratio

    def finish(self, sim=None):
        self.compute()

    def range_note(self) -> str:
        """A sentence when the loading used a membrane thinner than THICKNESS_FLOOR ('' otherwise)."""
        L = self.used.get("membrane_thickness")
        if L is None or L >= THICKNESS_FLOOR:
            return ""
        eps = self.used["thickness_strain"]
        return (f"the membrane thickness L0 / (1 + eps) = {L * 1e9:.2g} nm at eps = {eps:.2f} "
                f"is below {THICKNESS_FLOOR * 1e9:g} nm, thinner than a bilayer's core")

    def summary(self) -> list[str]:
        return [f"C/C_b at the end of the loading {float(self.ratio[-1]):.3g}"] if self.ratio is not None else []

    def derived(self) -> dict:
        out = {"loading_model": self.name}
        if self.ratio is not None:
            out["concentration_ratio_final"] = float(self.ratio[-1])
            out["loading_duration"] = self.cfg.duration
            out.update(self.used)
            out["loading_model_range"] = self.range_note()
        return out

    def datasets(self) -> dict:
        if self.ratio is None:
            return {}
        return {"loading/time": (self.time, "s", "time since the start of the loading (the maximum porosity for "
                                               "max-porosity, the first open pore for pore-history and "
                                               "mean-porosity: loading_start_time)"),
                "loading/concentration_ratio": (self.ratio, "1", f"C/C_b in the cytoplasm ({self.name})")}


def make_factory(name: str):
    def factory(cfg: LoadingConfig, context):
        return LoadingModel(cfg, context, name)
    return factory
