import json

import numpy as np
import pytest
import torch

from posefix.diffusion import NetworkConfig
from posefix.errors import PosefixWeightsError
from posefix.hub import available
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig


@pytest.fixture
def saved(tmp_path, walking):
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=100.0, residual_scale_by_span=[30.0] * 51)
    model = Repairer(RepairerConfig(network=NetworkConfig(kind="mixer", width=16, depth=1), normalisation=norm))
    torch.manual_seed(0)
    for p in model.network.parameters():
        p.data.normal_(0, 0.02)
    return model, model.save_pretrained(tmp_path / "model", card="# test card\n")


def test_round_trip_gives_the_same_repair(saved, walking):
    model, folder = saved
    assert {p.name for p in folder.iterdir()} == {"model.safetensors", "config.json", "CARD.md"}
    config = json.loads((folder / "config.json").read_text())
    assert len(config["weights_sha256"]) == 64 and config["format_version"] == 1
    loaded = Repairer.from_pretrained(folder)
    values = walking.positions[:50].copy()
    values[::2, 4] = np.nan
    a = model.repair(values, steps=2, samples=1, seed=0).positions
    b = loaded.repair(values, steps=2, samples=1, seed=0).positions
    np.testing.assert_allclose(a, b, atol=0.5)  # weights are stored in half precision


def _rewrite(folder, tensors):
    from safetensors.torch import save_file

    from posefix.hub import sha256_of

    save_file(tensors, folder / "model.safetensors")
    config = json.loads((folder / "config.json").read_text())
    config["weights_sha256"] = sha256_of(folder / "model.safetensors")
    (folder / "config.json").write_text(json.dumps(config))


def test_loading_is_strict(saved):
    from safetensors.torch import load_file

    _, folder = saved
    tensors = load_file(folder / "model.safetensors")
    _rewrite(folder, {**tensors, "extra.weight": torch.zeros(2)})
    with pytest.raises(PosefixWeightsError, match="Unexpected key"):
        Repairer.from_pretrained(folder)
    missing = dict(tensors)
    missing.pop("out.bias")
    _rewrite(folder, missing)
    with pytest.raises(PosefixWeightsError, match="Missing key"):
        Repairer.from_pretrained(folder)
    _rewrite(folder, {**tensors, "out.bias": torch.zeros(7)})
    with pytest.raises(PosefixWeightsError, match="size mismatch"):
        Repairer.from_pretrained(folder)


def test_corrupted_files_and_versions_are_refused(saved):
    _, folder = saved
    weights = folder / "model.safetensors"
    data = weights.read_bytes()
    weights.write_bytes(data[: len(data) // 2])
    with pytest.raises(PosefixWeightsError, match="sha256"):
        Repairer.from_pretrained(folder)
    with pytest.raises(PosefixWeightsError, match="not a readable safetensors"):
        Repairer.from_pretrained(folder, verify=False)
    weights.write_bytes(data)
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, "format_version": 99}))
    with pytest.raises(PosefixWeightsError, match="newer than this posefix"):
        Repairer.from_pretrained(folder)
    (folder / "config.json").write_text(json.dumps({**config, "kind": "refiner"}))
    with pytest.raises(PosefixWeightsError, match="not a 'repairer'"):
        Repairer.from_pretrained(folder)
    with pytest.raises(PosefixWeightsError, match="no repairer called 'nope'"):
        Repairer.from_pretrained("nope")


def test_rigid_lengths_naming_a_missing_joint_are_refused(saved):
    _, folder = saved
    config = json.loads((folder / "config.json").read_text())
    config["rigid"] = {"pairs": [[0, 30]], "lengths_mm": [100.0]}
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(PosefixWeightsError, match="rigid lengths name joint 30, but the skeleton has 25 joints"):
        Repairer.from_pretrained(folder)
    config["rigid"] = {"pairs": [[0, 1]], "lengths_mm": []}
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(PosefixWeightsError, match="1 rigid pairs but 0 lengths"):
        Repairer.from_pretrained(folder)


def test_shipped_repairer_is_listed_and_loads():
    names = [m["name"] for m in available()]
    assert "cmu25-repairer" in names
    model = Repairer.from_pretrained("cmu25")
    assert model.skeleton == "cmu25" and model.config.window == 50
