"""A third-party plugin: TRT whose antisymmetric relaxation time is set directly (not via Lambda)."""
import attrs

from core import hookimpl
from core.registry import ComponentSpec


@attrs.frozen(kw_only=True)
class FixedMinusConfig:
    tau_minus: float = 1.0


@attrs.frozen(kw_only=True)
class FixedMinusTRT:
    tau_minus: float

    def relaxation_rates(self, tau):
        return 1.0 / tau, 1.0 / self.tau_minus

    def describe(self):
        return {"collision": "trt-fixed-minus", "tau_minus": self.tau_minus}


@hookimpl
def squeezelab_components():
    return [ComponentSpec(kind="collision", name="trt-fixed-minus", config_cls=FixedMinusConfig,
                          factory=lambda cfg, ctx: FixedMinusTRT(tau_minus=cfg.tau_minus),
                          summary="TRT with a fixed antisymmetric relaxation time")]
