"""Loose input is refused up front with the project's own error; a broken model is named, not the input."""

import numpy as np
import pytest
import torch

from posefix import LinearInterpolation, Pipeline, Repairer
from posefix.adapters import CallablePredictor, ZeroVelocity
from posefix.diffusion import NetworkConfig
from posefix.errors import PosefixInputError, PosefixModelError
from posefix.models.repairer import Normalisation, RepairerConfig


@pytest.fixture(scope="module")
def shipped():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture
def holes(walking):
    values = walking.positions[:50].copy()
    values[::4, 3] = np.nan
    return values


@pytest.mark.parametrize(("change", "message"), [
    (lambda v: v > 0, "real coordinates"),
    (lambda v: v.astype(np.complex64), "real coordinates"),
    (lambda v: np.where(np.isnan(v), v, v / 10), "look like centimetres"),
    (lambda v: np.where(np.isnan(v), v, v / 1000), "look like metres"),
    (lambda v: np.concatenate([v[:1, :1] * 0 + 1e30, v[:1, 1:]], axis=1).repeat(50, axis=0), "far beyond any body"),
    (lambda v: v[None][:0], "batch of zero sequences"),
])
def test_positions_that_cannot_be_millimetres_of_a_body_are_refused(holes, change, message):
    for stage in (LinearInterpolation(), Repairer.from_pretrained("cmu25")):
        with pytest.raises(PosefixInputError, match=message):
            stage.repair(change(holes))


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"steps": 2.7}, "steps must be a whole number"),
    ({"samples": 0}, "samples must be at least 1"),
    ({"seed": "abc"}, "seed must be a whole number"),
    ({"seed": -1}, "seed must be at least 0"),
    ({"fps": True}, "fps must be a number"),
    ({"fps": 1e-9}, "fps must be between"),
    ({"fps": float("nan")}, "positive number"),
    ({"colour": "red"}, "has no option 'colour'"),
])
def test_repair_arguments_of_the_wrong_kind_are_refused(shipped, holes, kwargs, message):
    with pytest.raises(PosefixInputError, match=message):
        shipped.repair(holes, **kwargs)


def test_forecast_arguments_and_predictor_settings_of_the_wrong_kind_are_refused(walking):
    pipe = Pipeline(predictor=ZeroVelocity())
    with pytest.raises(PosefixInputError, match="horizon must be a whole number"):
        pipe(walking.positions, horizon=2.5)
    with pytest.raises(PosefixInputError, match="seed must be a whole number"):
        pipe(walking.positions, horizon=2, seed="abc")
    with pytest.raises(PosefixInputError, match="positive number"):
        CallablePredictor(lambda o, h: o, skeleton="cmu25", fps=-1)
    with pytest.raises(PosefixInputError, match="frames per second"):
        ZeroVelocity(fps=True)


def test_unknown_config_fields_are_refused(walking):
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=100.0, residual_scale_by_span=[30.0] * 51)
    with pytest.raises(ValueError, match="defualt_steps"):
        RepairerConfig(normalisation=norm, defualt_steps=3)
    with pytest.raises(ValueError, match="default_steps"):
        RepairerConfig(normalisation=norm, default_steps=0)


def test_a_broken_model_is_named_instead_of_the_input(walking, holes):
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=0.0, residual_scale_by_span=[30.0] * 51)
    zero_scale = Repairer(RepairerConfig(network=NetworkConfig(width=16, depth=1), normalisation=norm))
    with pytest.raises(PosefixModelError, match="the Repairer returned NaN or Inf"):
        zero_scale.repair(holes)
    broken = Repairer.from_pretrained("cmu25")
    with torch.no_grad():
        next(broken.network.parameters()).fill_(float("nan"))
    with pytest.raises(PosefixModelError, match="weights or configuration are broken"):
        broken.repair(holes)
    nan_predictor = CallablePredictor(lambda o, h: o[:, -1:].repeat(1, h, 1, 1) * float("nan"), skeleton="cmu25")
    with pytest.raises(PosefixModelError, match="CallablePredictor.predict returned NaN"):
        Pipeline(pre=LinearInterpolation(), predictor=nan_predictor)(holes, horizon=3)
