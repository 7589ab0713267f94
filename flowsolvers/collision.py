"""Collision models: declarative descriptions the stream-collide kernel is built from.

A collision model gives the two relaxation rates (omega+, omega-) of the symmetric and antisymmetric
parts of the populations. BGK is the single-rate case (the study's Eq. 3); TRT fixes the "magic"
combination Lambda = (tau+ - 1/2)(tau- - 1/2).
"""
from __future__ import annotations

import attrs

from core.scene import in_range, quantity


@attrs.frozen(kw_only=True)
class BGKCollision:
    """Single relaxation time (BGK): omega+ = omega- = 1/tau (the study's Eq. 3)."""

    name = "bgk"

    def relaxation_rates(self, tau: float) -> tuple[float, float]:
        return 1.0 / tau, 1.0 / tau

    def describe(self) -> dict:
        return {"collision": "bgk"}


@attrs.frozen(kw_only=True)
class TRTConfig:
    magic_parameter: float = quantity(
        3.0 / 16.0, None,
        "Lambda = (tau+ - 1/2)(tau- - 1/2); 3/16 puts halfway bounce-back walls exactly halfway",
        check=in_range(0.0, 10.0, lo_open=True))


@attrs.frozen(kw_only=True)
class TRTCollision:
    """Two relaxation times (Ginzburg): omega+ = 1/tau sets the viscosity, omega- follows from Lambda."""

    magic_parameter: float = 3.0 / 16.0
    name = "trt"

    def relaxation_rates(self, tau: float) -> tuple[float, float]:
        tau_minus = self.magic_parameter / (tau - 0.5) + 0.5
        return 1.0 / tau, 1.0 / tau_minus

    def describe(self) -> dict:
        return {"collision": "trt", "magic_parameter": self.magic_parameter}


def make_bgk(config, context):
    return BGKCollision()


def make_trt(config: TRTConfig, context):
    return TRTCollision(magic_parameter=config.magic_parameter)
