import pytest
import torch

from posefix.diffusion import CosineSchedule, DDIMSampler, DDPMSampler, NetworkConfig, build_network, make_sampler, reference_config


def test_cosine_schedule_matches_the_paper_setup():
    schedule = CosineSchedule(50)
    assert schedule.betas.max() <= 0.5 and torch.all(schedule.betas > 0)
    assert torch.all(schedule.alpha_bar[1:] < schedule.alpha_bar[:-1])
    # The smallest noise level is about 0.04 data units (NOTES.md).
    assert abs(float((1 - schedule.alpha_bar[0]).sqrt()) - 0.041) < 0.005


def test_samplers_recover_x0_given_a_perfect_denoiser():
    schedule = CosineSchedule(50)
    x0 = torch.randn(3, 5, 4, 3)
    oracle = lambda x_t, t: x0  # noqa: E731
    noise = torch.randn(x0.shape, generator=torch.Generator().manual_seed(0))
    for sampler in (DDPMSampler(schedule), DDIMSampler(schedule, 5), DDIMSampler(schedule, 1)):
        torch.testing.assert_close(sampler.sample(oracle, noise, torch.Generator().manual_seed(1)), x0, atol=1e-3, rtol=1e-4)


def test_ddim_visits_evenly_spaced_steps_and_make_sampler_picks_by_steps():
    schedule = CosineSchedule(50)
    assert DDIMSampler(schedule, 5).timesteps() == [49, 37, 24, 12, 0]
    assert isinstance(make_sampler(schedule, 50), DDPMSampler) and isinstance(make_sampler(schedule, None), DDPMSampler)
    assert make_sampler(schedule, 3).steps == 3


def test_networks_map_inputs_to_velocity_of_the_right_shape():
    inputs, t = torch.randn(2, 50, 25, 8), torch.tensor([0, 49])
    for config in (NetworkConfig(kind="mixer", width=32, depth=2), NetworkConfig(kind="frames", width=32, depth=2, heads=4),
                   reference_config().model_copy(update={"depth": 1})):
        out = build_network(config)(inputs, t)
        assert out.shape == (2, 50, 25, 3)


def test_a_grown_network_starts_out_computing_what_the_shallower_one_did():
    from posefix.diffusion.networks import grow_depth

    inputs, t = torch.randn(2, 50, 25, 8), torch.tensor([3, 49])
    for kind in ("mixer", "frames"):
        shallow = build_network(NetworkConfig(kind=kind, width=32, depth=1, heads=4))
        for parameter in shallow.parameters():  # trained-looking weights: the zero-initialised layers too
            torch.nn.init.normal_(parameter, std=0.1)
        deep = build_network(NetworkConfig(kind=kind, width=32, depth=3, heads=4))
        grow_depth(deep, shallow.state_dict())
        assert len(deep.temporal) == 3
        with torch.no_grad():
            expected = shallow(inputs, t)
            assert expected.abs().mean() > 0.01  # not the zero map an untrained network computes
            torch.testing.assert_close(deep(inputs, t), expected, atol=1e-5, rtol=1e-5)
        with pytest.raises(ValueError, match="same kind and width"):
            grow_depth(build_network(NetworkConfig(kind=kind, width=16, depth=3, heads=4)), shallow.state_dict())
    reference = reference_config().model_copy(update={"depth": 1})
    with pytest.raises(ValueError, match="only mixer and frames networks can be grown"):
        grow_depth(build_network(reference.model_copy(update={"depth": 2})), build_network(reference).state_dict())


def test_the_frame_networks_attention_computes_multihead_attention():
    from posefix.diffusion.networks import _TemporalAttention

    torch.manual_seed(0)
    block = _TemporalAttention(32, 4)
    x = torch.randn(3, 25, 32)
    expected = block.attention(x, x, x, need_weights=False)[0]
    torch.testing.assert_close(block(x), expected, atol=1e-5, rtol=1e-4)


def test_a_steps_modulations_are_kept_in_inference_and_remade_when_the_weights_change():
    torch.manual_seed(0)
    inputs, t = torch.randn(3, 50, 25, 8), torch.full((3,), 40)
    for kind in ("mixer", "frames"):
        network = build_network(NetworkConfig(kind=kind, width=32, depth=2, heads=4))
        for parameter in network.parameters():  # trained-looking weights: the zero-initialised layers too
            torch.nn.init.normal_(parameter, std=0.1)
        original = {name: value.clone() for name, value in network.state_dict().items()}

        def computed_afresh():  # with gradients on, nothing is kept
            return network(inputs, t).detach()

        expected = computed_afresh()
        with torch.inference_mode():
            first, again = network(inputs, t), network(inputs, t)
        with torch.no_grad():  # kept under inference_mode, used outside it
            outside = network(inputs, t)
        torch.testing.assert_close(first, expected, atol=1e-5, rtol=1e-5)
        assert torch.equal(first, again) and torch.equal(first, outside)
        with torch.no_grad():
            network.temporal[1].film.bias.add_(0.5)  # in place, as an optimiser step does
            changed = network(inputs, t)
        torch.testing.assert_close(changed, computed_afresh(), atol=1e-5, rtol=1e-5)
        assert (changed - first).abs().max() > 1e-3
        network.load_state_dict(original)
        with torch.inference_mode():
            torch.testing.assert_close(network(inputs, t), expected, atol=1e-5, rtol=1e-5)
            mixed = torch.tensor([40, 40, 7])  # steps that differ across the batch: each element's own
            torch.testing.assert_close(network(inputs, mixed)[:2], expected[:2], atol=1e-5, rtol=1e-5)
            assert (network(inputs, mixed)[2] - expected[2]).abs().max() > 1e-3
