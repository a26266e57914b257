import sys
import textwrap

import numpy as np
import pytest
import torch

from posefix.adapters import CallablePredictor, ConstantVelocity, ZeroVelocity, load_predictor
from posefix.errors import PosefixInputError


def test_zero_and_constant_velocity_values():
    observed = torch.zeros(1, 4, 2, 3)
    observed[0, :, :, 0] = torch.arange(4.0)[:, None] * 10  # moves 10 mm a frame along x
    zero = ZeroVelocity().predict(observed, 3)
    assert torch.equal(zero, observed[:, -1:].repeat(1, 3, 1, 1))
    constant = ConstantVelocity().predict(observed, 3)
    np.testing.assert_allclose(constant[0, :, 0, 0].numpy(), [40, 50, 60])


def test_load_predictor_by_name_and_by_factory(tmp_path, monkeypatch):
    assert isinstance(load_predictor("zero-velocity", skeleton="h36m22"), ZeroVelocity)
    module = tmp_path / "my_forecaster.py"
    module.write_text(textwrap.dedent("""
        from posefix.adapters import CallablePredictor
        def make():
            return CallablePredictor(lambda obs, h: obs[:, -1:].repeat(1, h, 1, 1), skeleton="cmu25", observed_frames=3)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    predictor = load_predictor("my_forecaster:make")
    assert predictor.observed_frames == 3
    with pytest.raises(PosefixInputError, match="unknown predictor"):
        load_predictor("lstm")
    with pytest.raises(PosefixInputError, match="cannot import"):
        load_predictor("no_such_module_here:make")
    with pytest.raises(PosefixInputError, match="has no 'nothing'"):
        load_predictor("my_forecaster:nothing")
    sys.modules.pop("my_forecaster", None)


def test_callable_predictor_validates_its_arguments():
    with pytest.raises(PosefixInputError, match="needs a callable"):
        CallablePredictor(3, skeleton="cmu25")
    with pytest.raises(PosefixInputError, match="unknown skeleton"):
        CallablePredictor(lambda o, h: o, skeleton="nope")
