"""A user-defined effect, as a user would write one in their own module."""

from dataclasses import replace

from microwalk_ros.studies import Effect, Experiment


class AmplitudeScale(Effect):
    """Every drive amplitude scaled by a constant factor (a miscalibrated amplifier)."""

    name = "amplitude_scale"
    params = {"factor": (0.3, 2.0, 1.0, "1", "drive amplitude factor")}

    def apply(self, exp: Experiment, values: dict[str, float]) -> Experiment:
        return replace(exp, condition=replace(exp.condition, amplitude_v=exp.condition.amplitude_v * values["factor"]))
